"""One sampling period of the plant in plain Python: the voltages held, the physics stepped as the episodes do.

With `ModelOptions.integrator` "RK4-forward" (the default): the classic Runge-Kutta method written out here,
y = (qpos, qvel, act), y' = (qvel, qacc, act_dot) from `mj_forward` at the first stage and from
`mj_forwardSkip(mjSTAGE_POS)` at the three others (positions' stage held over the step, as the compiled
loop holds it). Otherwise `substeps` calls of MuJoCo's `mj_step`. Nothing of the compiled loop is used.
"""

from __future__ import annotations

import mujoco

from puma_env.model.options import RUNGE_KUTTA, ModelOptions


def period(model: mujoco.MjModel, data: mujoco.MjData, options: ModelOptions | None = None) -> None:
    """Advance `data` by one sampling period of `options` (default `ModelOptions()`), its controls held."""
    o = options or ModelOptions()
    if o.integrator != RUNGE_KUTTA:
        for _ in range(o.substeps):
            mujoco.mj_step(model, data)
        return
    h = model.opt.timestep
    for _ in range(o.substeps):
        q, v, a = data.qpos.copy(), data.qvel.copy(), data.act.copy()
        slopes = []
        for stage, advance in enumerate((0.0, h / 2, h / 2, h)):
            if stage:
                dq, dv, da = slopes[-1]
                data.qpos[:], data.qvel[:], data.act[:] = q + advance * dq, v + advance * dv, a + advance * da
                mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_POS, 0)
            else:
                mujoco.mj_forward(model, data)
            slopes.append((data.qvel.copy(), data.qacc.copy(), data.act_dot.copy()))
        weights = (1.0, 2.0, 2.0, 1.0)
        data.qpos[:] = q + h / 6 * sum(w * s[0] for w, s in zip(weights, slopes, strict=True))
        data.qvel[:] = v + h / 6 * sum(w * s[1] for w, s in zip(weights, slopes, strict=True))
        data.act[:] = a + h / 6 * sum(w * s[2] for w, s in zip(weights, slopes, strict=True))
        data.time += h
