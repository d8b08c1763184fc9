"""Part B of lecture 6: policy gradient methods (lecture §3; Peters & Schaal 2006, 2008).

Modules, one per idea of the lecture:

* :mod:`.lqr` — the linear-quadratic regulator whose J, ∇J and Fisher matrix are known in closed form,
  its policy (``task.policy``) and its batched simulator (:func:`.lqr.simulate`);
* :mod:`.policies` — linear Gaussian, softmax and logistic policies with their scores, Fisher matrices, KL;
* :mod:`.rollouts` — batched roll-outs of Gymnasium vector envs into :class:`Trajectories`, samplers;
* :mod:`.finite_differences` — §3.2, regression on perturbations;
* :mod:`.reparameterization` — §3.2 box, chain-rule Hessian, conditioning, invariance;
* :mod:`.likelihood_ratio` — §3.3, REINFORCE and GPOMDP with baselines;
* :mod:`.natural_gradient` — §3.4, Fisher matrix, regularised solve, KL step, KL line search;
* :mod:`.enac` — §3.4, episodic Natural Actor-Critic: F⁻¹g by regression, no F formed;
* :mod:`.random_search` — basic random search (Mania et al. 2018), the sanity baseline;
* :mod:`.features` — feature maps for linear policies (the pendulum swing-up features);
* :mod:`.training` — one training loop for all estimators and step rules, with its history;
* :mod:`.comparison` — the fair comparison of all methods (tasks, tuning, learning curves);
* :mod:`.envs` — pymunk tasks registered as ``course/Throw-v0`` and ``course/PendulumSwingUp-v0``,
  and CartPole's state scale.

Every public function refuses bad input (NaN, complex, wrong shapes, zero counts, non-generators)
with a ``ValueError`` that names the parameter.
"""

from .trajectories import GradientEstimate, Trajectories

__all__ = ["GradientEstimate", "Trajectories"]
