%YAML 1.2
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 152.07967903973648, 0., 79.557414793535216, 0.,
       152.07967903973648, 58.465279531685958, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
imageSize: !!opencv-matrix
   rows: 1
   cols: 2
   dt: i
   data: [ 160, 120 ]
