Shape "ok"
  Shape "sphere" "float radius" [ 1 2
