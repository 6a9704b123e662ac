"""Learned accumulation in the manner of PCAc (Huang et al., ECCV 2022), trained with exact simulator truth.

``em-pcac`` (ego-motion) and ``dyn-pcac`` (dynamic correction) run a small plain-torch network
over the last N radar scans (default 5): a per-scan k-NN edge-convolution encoder, an ego head
(weighted Doppler least squares + Sinkhorn soft matching that fits each scan's interval, or a
weighted planar Kabsch without Doppler), a spatio-temporal module on the ego-compensated window
(static / dynamic / clutter and an offset to the instance centre), test-time instances by
clustering, and a constant twist per instance. See ``docs/pcac.md``.

=====================  ====================================================================
module                 what it holds
=====================  ====================================================================
``config``             :class:`PcacConfig` (presets ``default``, ``no-doppler``, ``tiny``)
``data``               inputs of a window, from observations only; padding into batches
``targets``            exact training targets from the truth (the only reader of Truth)
``dataset``            training windows over generated trees or simulator frames
``model``              the network (:class:`~accumulate.pcac.model.PcacModel`)
``geometry``           differentiable SE(3) / SE(2) helpers
``losses``             the training losses (metres, m/s)
``clustering``         test-time instances
``train``, ``cli``     the training loop; ``radsim train-accumulator``
``inference``          checkpoint loading, the test-time pipeline of a window
``methods``            :class:`PcacEgo` (``em-pcac``), :class:`PcacCorrector` (``dyn-pcac``)
``metrics``            segmentation IoU, instance precision / recall, motion and ego errors
=====================  ====================================================================

Importing this package does not import torch (its modules do). ``accumulate/registry.py``
registers the two methods as ``"accumulate.pcac.methods:PcacEgo"`` and ``":PcacCorrector"``
strings, so torch is imported only when one is built.
"""
