Shape "both-in-main-dir"
