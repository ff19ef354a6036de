Shape "both-in-inc-dir (wrong)"
