"""Draw the block diagram of the model-following loop (for the docs)."""

import matplotlib.pyplot as plt
from matplotlib.patches import FancyBboxPatch

# name: (left, bottom, width, text); every box is 0.9 high
BOXES = {
    'reference': (0.1, 4.1, 1.5, 'reference\n$R(t)$'),
    'nominal_controller': (2.3, 4.1, 2.3, 'nominal controller\n(LQR, DI, any)'),
    'nominal_model': (5.6, 4.1, 2.6, "nominal model\n$X_d' = f^*(X_d, U_d)$"),
    'plant': (0.1, 2.1, 2.3, "plant\n$X' = f(X, U) + d(X)$"),
    'controller': (3.4, 2.1, 3.0, 'model-following controller\n'
                   '$G V = H - \\hat d(X, V)$'),
    'approximate': (7.4, 2.1, 2.5, 'approximate system\n'
                    "$X_a' = f_0 + G V + \\hat d + X - X_a$"),
    'adaptive_law': (3.4, 0.1, 3.0, 'adaptive law\n'
                     "$W_i' = \\gamma_i e_{ai} \\Phi_i - \\gamma_i\\sigma_i W_i$"),
}
# (start, end, label, label position)
ARROWS = [
    ((1.6, 4.55), (2.3, 4.55), '$R, \\dot R, \\ddot R$', (1.95, 4.7)),
    ((4.6, 4.55), (5.6, 4.55), '$U_d$', (5.1, 4.7)),
    ((3.9, 4.1), (3.9, 3.0), '$U_d$', (3.65, 3.55)),
    ((6.4, 4.1), (5.9, 3.0), '$X_d, f^*$', (6.55, 3.55)),
    ((3.4, 2.75), (2.4, 2.75), '$U$', (2.9, 2.85)),
    ((2.4, 2.35), (3.4, 2.35), '$X$', (2.9, 2.45)),
    ((6.4, 2.75), (7.4, 2.75), '$U, U_s, \\hat d$', (6.9, 2.85)),
    ((7.4, 2.35), (6.4, 2.35), '$X_a$', (6.9, 2.45)),
    ((4.9, 1.0), (4.9, 2.1), '$W$', (5.05, 1.55)),
    ((8.6, 2.1), (6.4, 0.55), '$e_a = X - X_a$', (7.9, 1.2)),
    ((1.25, 2.1), (3.4, 0.55), '$X, U, U_s$', (1.9, 1.2)),
]


def draw():
    fig, ax = plt.subplots(figsize=(10, 5.2))
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 5.1)
    ax.axis('off')
    for left, bottom, width, text in BOXES.values():
        ax.add_patch(FancyBboxPatch((left, bottom), width, 0.9,
                                    boxstyle='round,pad=0.04', fc='#eef3fb',
                                    ec='#2b5797'))
        ax.text(left + width / 2, bottom + 0.45, text, ha='center',
                va='center', fontsize=8.5)
    for start, end, label, where in ARROWS:
        ax.annotate('', xy=end, xytext=start,
                    arrowprops=dict(arrowstyle='->', color='#444'))
        ax.text(*where, label, fontsize=8, color='#a33', ha='center')
    fig.tight_layout()
    return fig


if __name__ == '__main__':
    draw().savefig('block_diagram.png', dpi=120)
