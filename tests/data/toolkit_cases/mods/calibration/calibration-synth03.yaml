%YAML 1.2
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 259.21688655390199, 0., 127.65474213448378, 0.,
       259.21688655390199, 90.353696001700087, 0., 0., 1. ]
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
