"""Plots of a registration: the per-frame reprojection residual, the marker path on the image."""
from __future__ import annotations

from pathlib import Path

from common_pkg.output_files import atomic_path
import numpy as np
from validation_pkg.registration.from_bag import BagRegistration
from validation_pkg.registration.solver import project

RESIDUAL_PLOT = 'registration_residual.png'
PATH_PLOT = 'registration_image_path.png'


def write_plots(reg: BagRegistration, out_dir: str | Path) -> list[Path]:
    """Write the residual and image-path plots into out_dir; return their paths."""
    # matplotlib only when plotting: it costs 0.6-1 s of every start of register_camera.
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s, d = reg.solution, reg.data
    t_s = (d.t_ns - d.t_ns[0]) * 1e-9 if len(d.t_ns) else np.zeros(0)
    inlier = np.zeros(len(d.t_ns), dtype=bool)
    inlier[s.inliers] = True
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t_s, s.residual_px, color='0.6', lw=0.8, label='every matched frame')
    ax.plot(t_s[inlier], s.residual_px[inlier], '.', ms=3, color='tab:blue',
            label=f'used ({inlier.sum()})')
    if (~inlier).any():
        ax.plot(t_s[~inlier], s.residual_px[~inlier], 'x', ms=3, color='tab:red',
                label='not used (not selected or outlier)')
    ax.set_xlabel('time since first estimate (s)')
    ax.set_ylabel('reprojection residual (px)')
    ax.set_title(f'reprojection RMSE {s.reprojection_rmse_px:.3f} px over the frames used, '
                 f'condition number {s.condition_number:.1f}')
    ax.grid(alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    residual_path = out / RESIDUAL_PLOT
    with atomic_path(residual_path) as partial:   # a kill mid-way leaves no half PNG
        fig.savefig(partial, dpi=110)
    plt.close(fig)

    uv_model = project(d.k_matrix, s.T_cam_rcm, d.xyz_rcm_m, d.dist_coeffs)
    w, h = d.image_size
    fig, ax = plt.subplots(figsize=(7, 5.6))
    ax.plot(d.uv_px[:, 0], d.uv_px[:, 1], '.', ms=2, color='tab:green',
            label='tracked marker (estimates)')
    ax.plot(uv_model[:, 0], uv_model[:, 1], '-', lw=0.8, color='tab:purple',
            label='marker by kinematics and the registration')
    if (~inlier).any():
        ax.plot(d.uv_px[~inlier, 0], d.uv_px[~inlier, 1], 'x', ms=3, color='tab:red',
                label='not used')
    if w and h:
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
    else:
        ax.invert_yaxis()
    ax.set_aspect('equal')
    ax.set_xlabel('u (px)')
    ax.set_ylabel('v (px)')
    ax.set_title('estimated marker path over the image')
    ax.legend(loc='lower right', fontsize=8)
    fig.tight_layout()
    path_path = out / PATH_PLOT
    with atomic_path(path_path) as partial:
        fig.savefig(partial, dpi=110)
    plt.close(fig)
    return [residual_path, path_path]
