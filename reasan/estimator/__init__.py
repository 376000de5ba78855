"""The exteroceptive estimator: from 15 frames of Mid-360 range grids and IMU readings to the 180
horizontal rays the shield and navigation policies take, learnt by supervision in simulation.

Modules, one job each:

* ``model``: the paper's Transformer + U-Net network (``RayEstimator``) and the Table II ablations
  (``gru``, ``convgru``; ``agg`` = the main network with plain Huber loss), ``build_estimator(variant)``;
* ``loss``: the conservative loss (over-estimates cost double, near ranges pushed short) and Huber;
* ``dataset``: ``ShardWriter`` stores frames of parallel worlds as episode-contiguous .npy shards while
  simulating; ``ShardDataset`` memory-maps them and serves samples with their 15-frame histories;
* ``trainer``: ``EstimatorTrainCfg`` and ``EstimatorTrainer`` (AdamW, cosine schedule, best/last
  checkpoints, TensorBoard, time budget, resume);
* ``export``: ONNX (grid, imu -> rays) with metadata, checked against torch.

The command line (``reasan-train estimator``) is ``reasan.cli.estimator``.

Units: grids and rays are normalised by 3 m (1.0 = 3 m) at the network; shards store grids in metres.
"""
