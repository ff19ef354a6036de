Include "inc/depth3.inc"
