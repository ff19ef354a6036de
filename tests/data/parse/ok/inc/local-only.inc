Shape "local-only"
