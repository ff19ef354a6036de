Shape "ok"
Include "inc/self.inc"
