Shape "too deep"
