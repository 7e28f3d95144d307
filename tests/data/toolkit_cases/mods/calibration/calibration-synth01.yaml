%YAML 1.2
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 207.41275870678177, 0., 125.80639947595446, 0.,
       207.41275870678177, 92.227992975418687, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
imageSize: !!opencv-matrix
   rows: 1
   cols: 2
   dt: i
   data: [ 256, 192 ]
