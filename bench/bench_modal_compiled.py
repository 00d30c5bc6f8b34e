"""How fast could a compiled modal step be? (the reduced method's target; docs/performance.md, "Not met: a
reduced method at RTF >= 50".)

The modal step's common case (one pantograph in contact, every dropper taut) as one numba kernel: the predictor,
the contact force, the new modal state and the slack test's product with every dropper. Beside it, alternated: the
bare product (BLAS dgemv, its floor) and the modal Simulation.step in numpy, at the converged 1 m / 2 ms at 200 km/h,
where the droppers stay taut. The kernel leaves out the pantograph, the contact point, the step's result and the
slack path, so it is a lower bound for a compiled step. numba is not a dependency of the package: run this in a
venv of its own,

    python3 -m venv /tmp/nb && /tmp/nb/bin/pip install numba numpy scipy PyYAML
    /tmp/nb/bin/python -m bench.bench_modal_compiled

(it exits with a message when numba is missing). Prints microseconds per call.
"""
import sys
import time
import timeit

import numpy as np

try:
    import numba
except ImportError:
    sys.exit("bench_modal_compiled.py needs numba (not a dependency of catenary_ros): see its docstring")

from bench._common import SEED
from catenary_ros.core.config import load_model_config
from catenary_ros.core.simulation import make_simulation


@numba.njit
def common_step(e1, e3, q, W, G, phi_e, phi_g_e, n, a, r0, D, kk, kd, dres_n, t0, q_new, du_new):
    nm = q.shape[0]
    # 1. predictor h (into q_new), the wire at the contact point and the modal load of a unit contact force
    w_free = 0.0
    for m in range(nm):
        h = e1[m] * q[m] + W[m] + 2.0 * G[m]
        q_new[m] = h
        w_free += (n[0] * phi_e[0, m] + n[1] * phi_e[1, m] + n[2] * phi_e[2, m] + n[3] * phi_e[3, m]) * h
    p = (r0 - w_free) / a
    if p < 0.0:
        p = 0.0
    # 2. q[n+1], and the three-level shift (W from q[n], G[n])
    for m in range(nm):
        g = p * (n[0] * phi_g_e[0, m] + n[1] * phi_g_e[1, m] + n[2] * phi_g_e[2, m] + n[3] * phi_g_e[3, m])
        W[m] = e3[m] * q[m] + G[m]
        G[m] = g
        q_new[m] += g
    # 3. the slack test: every dropper's elongation, D q[n+1]
    np.dot(D, q_new, du_new)
    lowest = np.inf
    for j in range(du_new.shape[0]):
        t = t0[j] + kk[j] * du_new[j] + kd[j] * dres_n[j] * p
        if t < lowest:
            lowest = t
    return p, lowest


def main() -> None:
    cfg = load_model_config(SEED).with_overrides(element_length_m=1.0, time_step_s=0.002)
    cfg = cfg.with_numerics(method='modal')
    sim = make_simulation(cfg, speed_kmh=200.0, end='line')   # 200 km/h: droppers stay taut, the common case throughout
    while sim.position_m.max() < 4 * cfg.line.span_length_m:
        sim.step()
    cat = sim.catenary
    c = sim._contacts[0]
    el = c.element
    nm = cat._q.size
    args = dict(e1=cat._e1, e3=cat._e3, q=cat._q.copy(), W=cat._W.copy(), G=cat._G.copy(),
                phi_e=np.ascontiguousarray(el.phi), phi_g_e=np.ascontiguousarray(el.phi_g), n=c.n.copy(),
                a=float(sim._contact_diag[0] + c.n @ el.block @ c.n), r0=0.1, D=cat._D, kk=cat._dropper_kk,
                kd=cat._dropper_k, dres_n=c.n @ el.r_drop, t0=cat._dropper_t0.copy())
    q_new, du_new = np.zeros(nm), np.zeros(len(cat._dropper_kk))
    print('modes', nm, 'droppers', du_new.size, 'slack now', int(cat.slack_set.size))
    def kern():
        return common_step(*args.values(), q_new, du_new)
    kern()  # compile
    rng_q = np.random.default_rng(0).standard_normal(nm)
    N = 2000
    res = {'kernel': [], 'dgemv': [], 'numpy step': []}
    for rep in range(5):
        res['kernel'].append(min(timeit.repeat(kern, number=N, repeat=3)) / N * 1e6)
        res['dgemv'].append(min(timeit.repeat(lambda: cat._D.dot(rng_q), number=N, repeat=3)) / N * 1e6)
        t = time.process_time()
        for _ in range(300):
            sim.step()
        res['numpy step'].append((time.process_time() - t) / 300 * 1e6)
    for k, v in res.items():
        print(f'{k}: ' + ', '.join(f'{x:.1f}' for x in v) + f' us (median {np.median(v):.1f})')
    print(f'numba {numba.__version__}, numpy {np.__version__}; slack droppers at the end: {int(cat.slack_set.size)}')


if __name__ == '__main__':
    main()
