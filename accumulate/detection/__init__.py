"""PointPillars on radar point clouds and KITTI / View-of-Delft detection AP, in plain torch on CPU.

Modules (see docs/detection.md):

- :mod:`.iou` rotated BEV / 3D IoU (vectorised convex clipping), :mod:`.nms` rotated greedy NMS
- :mod:`.evaluate` VoD-devkit-equivalent AP (11 / 40 recall points, areas, ranges, protocols)
- :mod:`.pillars` voxelisation, :mod:`.model` the network, :mod:`.config` presets ``vod`` / ``slim``
- :mod:`.targets` anchors and assignment, :mod:`.losses`, :mod:`.inference` decoding
- :mod:`.data` VoD-layout samples and augmentation, :mod:`.train` training and checkpoints
- :mod:`.io` prediction files, :mod:`.synthetic` a tiny synthetic tree for tests
- ``cli_train`` / ``cli_detect`` / ``cli_evaluate``: ``radsim train-detector | detect | evaluate-detections``

Importing this package does not import torch; the model modules do.
"""
