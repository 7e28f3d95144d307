%YAML 1.2
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 127.14751341958548, 0., 78.566239307610715, 0.,
       127.14751341958548, 59.365957660499006, 0., 0., 1. ]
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
