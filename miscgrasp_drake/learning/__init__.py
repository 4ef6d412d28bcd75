"""Learning: grasp networks, contrastive enhancement, losses, data, training, checkpoints.

Never imports Drake. Entry points (import the submodules directly):

* ``networks``: ``available_networks()``, ``net_config(name, **overrides)``,
  ``build_network(config)``, the registry of MISCGrasp, its ablations, VGN and GIGA.
* ``config.NetConfig``; ``train.TrainConfig``, ``train.train(cfg)``.
* ``checkpoint.load_network(path)``; ``inference.predict_volumes(net, grid)``.
* ``dataset.GraspDataset`` (project and VGN layouts); ``cli.register_cli(subparsers)``.
"""
