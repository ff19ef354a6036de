Include "inc/depth2.inc"
