# SemanticKITTI's label definitions (from the dataset's semantic-kitti.yaml, API v1): raw ids of the
# .label files, the learning map to the 19 evaluated classes (0 = unlabeled / ignored), and the colours
# of its visualiser (given here as RGB; the original file lists them as BGR).
labels:
  0: unlabeled
  1: outlier
  10: car
  11: bicycle
  13: bus
  15: motorcycle
  16: on-rails
  18: truck
  20: other-vehicle
  30: person
  31: bicyclist
  32: motorcyclist
  40: road
  44: parking
  48: sidewalk
  49: other-ground
  50: building
  51: fence
  52: other-structure
  60: lane-marking
  70: vegetation
  71: trunk
  72: terrain
  80: pole
  81: traffic-sign
  99: other-object
  252: moving-car
  253: moving-bicyclist
  254: moving-person
  255: moving-motorcyclist
  256: moving-on-rails
  257: moving-bus
  258: moving-truck
  259: moving-other-vehicle
learning_map:
  0: 0
  1: 0
  10: 1
  11: 2
  13: 5
  15: 3
  16: 5
  18: 4
  20: 5
  30: 6
  31: 7
  32: 8
  40: 9
  44: 10
  48: 11
  49: 12
  50: 13
  51: 14
  52: 0
  60: 9
  70: 15
  71: 16
  72: 17
  80: 18
  81: 19
  99: 0
  252: 1
  253: 7
  254: 6
  255: 8
  256: 5
  257: 5
  258: 4
  259: 5
# training class -> the raw id that names and colours it
learning_map_inv:
  0: 0
  1: 10
  2: 11
  3: 15
  4: 18
  5: 20
  6: 30
  7: 31
  8: 32
  9: 40
  10: 44
  11: 48
  12: 49
  13: 50
  14: 51
  15: 70
  16: 71
  17: 72
  18: 80
  19: 81
color_map_rgb:
  0: [0, 0, 0]
  1: [255, 0, 0]
  10: [100, 150, 245]
  11: [100, 230, 245]
  13: [100, 80, 250]
  15: [30, 60, 150]
  16: [0, 0, 255]
  18: [80, 30, 180]
  20: [0, 0, 255]
  30: [255, 30, 30]
  31: [255, 40, 200]
  32: [150, 30, 90]
  40: [255, 0, 255]
  44: [255, 150, 255]
  48: [75, 0, 75]
  49: [175, 0, 75]
  50: [255, 200, 0]
  51: [255, 120, 50]
  52: [255, 150, 0]
  60: [150, 255, 170]
  70: [0, 175, 0]
  71: [135, 60, 0]
  72: [150, 240, 80]
  80: [255, 240, 150]
  81: [255, 0, 0]
  99: [50, 255, 255]
  252: [100, 150, 245]
  253: [255, 40, 200]
  254: [255, 30, 30]
  255: [150, 30, 90]
  256: [0, 0, 255]
  257: [100, 80, 250]
  258: [80, 30, 180]
  259: [0, 0, 255]
