Shape "second"
