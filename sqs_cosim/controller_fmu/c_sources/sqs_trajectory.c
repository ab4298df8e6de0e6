/* See sqs_trajectory.h. Each expression keeps trajectory.py's order of operations (Python
 * evaluates a + b * c - d * e as (a + (b * c)) - (d * e), as C does), and Python's ** is
 * libm's pow, called here too. */
#include "sqs_trajectory.h"

#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846

static void set6(double *v, double a, double b, double c, double d, double e, double f)
{
    v[0] = a; v[1] = b; v[2] = c; v[3] = d; v[4] = e; v[5] = f;
}

/* Python's float a // b: fmod, then the quotient rounded as floatobject.c's float_floor_div does. */
static double py_floordiv(double a, double b)
{
    double mod = fmod(a, b), div = (a - mod) / b, floordiv;
    if (mod != 0.0 && ((b < 0.0) != (mod < 0.0))) div -= 1.0;
    if (div != 0.0) {
        floordiv = floor(div);
        if (div - floordiv > 0.5) floordiv += 1.0;
    } else {
        floordiv = copysign(0.0, a / b);
    }
    return floordiv;
}

/* The helix's shape (Helix._shape, the paper's Sec. 6). */
static void helix(const double *h, double t, double *eta, double *eta_dot, double *eta_ddot)
{
    double r = h[SQS_TR_RADIUS], a = h[SQS_TR_OMEGA], b = h[SQS_TR_CLIMB];
    double c = cos(a * t), s = sin(a * t);
    set6(eta_dot, -r * a * s, r * a * c, b, 0.0, 0.0, a);
    set6(eta_ddot, -r * a * a * c, -r * a * a * s, 0.0, 0.0, 0.0, 0.0);
    set6(eta, r * c, r * s, b * t, 0.0, 0.0, h[SQS_TR_PSI0] + a * t);
}

/* The septic smoothstep h(tau) and its first two derivatives (trajectory._smoothstep). */
static double smooth_h(double tau)
{
    return pow(tau, 4.0) * (35.0 - 84.0 * tau + 70.0 * pow(tau, 2.0) - 20.0 * pow(tau, 3.0));
}

static void straight(const SqsTrajectory *tr, int k, double dt, double *eta, double *eta_dot, double *eta_ddot)
{
    const double *leg = tr->legs + SQS_LEG_SIZE * k;
    double psi = leg[2], c = cos(psi), s = sin(psi), v = tr->head[SQS_TR_SPEED];
    set6(eta, leg[0] + v * dt * c, leg[1] + v * dt * s, 0.0, 0.0, 0.0, psi);
    set6(eta_dot, v * c, v * s, 0.0, 0.0, 0.0, 0.0);
    set6(eta_ddot, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
}

/* A turn (Lawnmower._turn): the heading by the smoothstep, the position by the quadrature of
 * [cos, sin](pi h(s)) over [0, tau] (trajectory._turn_integrals). */
static void turn(const SqsTrajectory *tr, int k, double dt, double *eta, double *eta_dot, double *eta_ddot)
{
    const double *leg = tr->legs + SQS_LEG_SIZE * k;
    double big_t = tr->head[SQS_TR_TURN_DURATION], v = tr->head[SQS_TR_SPEED];
    double tau = dt / big_t, u = 1.0 - tau;
    double h = smooth_h(tau);
    double dh = 140.0 * pow(tau, 3.0) * pow(u, 3.0);
    double ddh = 420.0 * pow(tau, 2.0) * pow(u, 2.0) * (1.0 - 2.0 * tau);
    double sign = leg[3], psi_leg = leg[2];
    double psi = psi_leg + sign * PI * h;
    double psi_dot = sign * PI * dh / big_t;
    double psi_ddot = sign * PI * ddh / pow(big_t, 2.0);
    double ic = 0.0, is = 0.0;
    if (tau > 0.0) {
        for (int i = 0; i < SQS_GL_N; ++i) {
            double angle = PI * smooth_h(tau * tr->gl_nodes[i]), w = tau * tr->gl_weights[i];
            ic += w * cos(angle);
            is += w * sin(angle);
        }
    }
    double cl = cos(psi_leg), sl = sin(psi_leg);
    double dx = v * big_t * (cl * ic - sl * sign * is);
    double dy = v * big_t * (sl * ic + cl * sign * is);
    double x_end = leg[0] + tr->head[SQS_TR_LEG_LENGTH] * cl;
    double y_end = leg[1] + tr->head[SQS_TR_LEG_LENGTH] * sl;
    double c = cos(psi), s = sin(psi);
    set6(eta, x_end + dx, y_end + dy, 0.0, 0.0, 0.0, psi);
    set6(eta_dot, v * c, v * s, 0.0, 0.0, 0.0, psi_dot);
    set6(eta_ddot, -v * psi_dot * s, v * psi_dot * c, 0.0, 0.0, 0.0, psi_ddot);
}

/* Lawnmower._shape: before t = 0 along the first leg, after the last along the last. */
static void lawnmower(const SqsTrajectory *tr, double t, double *eta, double *eta_dot, double *eta_ddot)
{
    const double *h = tr->head;
    int n = tr->n_legs;
    if (t <= 0.0) {
        straight(tr, 0, t, eta, eta_dot, eta_ddot);
        return;
    }
    double kf = py_floordiv(t, h[SQS_TR_PERIOD]);
    int k = kf >= (double)n ? n - 1 : (int)kf;
    double local = t - k * h[SQS_TR_PERIOD];
    if (local <= h[SQS_TR_LEG_DURATION] || k == n - 1) straight(tr, k, local, eta, eta_dot, eta_ddot);
    else turn(tr, k, local - h[SQS_TR_LEG_DURATION], eta, eta_dot, eta_ddot);
}

/* _Placed.evaluate: origin + R_z(Delta) (p - p_shape(0)), psi + Delta (Fossen Eq. 2.18's yaw
 * factor); the derivatives' horizontal parts rotated alike. */
__attribute__((visibility("default")))
void sqs_trajectory_evaluate(const SqsTrajectory *tr, double t_s, double ref[18])
{
    const double *h = tr->head;
    double *eta = ref, *eta_dot = ref + 6, *eta_ddot = ref + 12;
    if ((int)h[SQS_TR_KIND] == SQS_TRAJ_HELIX) helix(h, t_s, eta, eta_dot, eta_ddot);
    else lawnmower(tr, t_s, eta, eta_dot, eta_ddot);
    if (h[SQS_TR_IDENTITY] != 0.0) return;
    double c = h[SQS_TR_COS], s = h[SQS_TR_SIN];
    double x = eta[0], y = eta[1];
    eta[0] = h[SQS_TR_SHIFT_X] + c * x - s * y;
    eta[1] = h[SQS_TR_SHIFT_Y] + s * x + c * y;
    eta[2] = h[SQS_TR_SHIFT_Z] + eta[2];
    eta[5] = eta[5] + h[SQS_TR_DELTA];
    for (double *v = eta_dot; v <= eta_ddot; v += 6) {
        x = v[0];
        y = v[1];
        v[0] = c * x - s * y;
        v[1] = s * x + c * y;
    }
}

__attribute__((visibility("default")))
int sqs_trajectory_table(const double head[SQS_TR_SIZE], const double gl[2 * SQS_GL_N], const double *legs,
                         const double *t_s, int n, double *ref)
{
    SqsTrajectory tr;
    memcpy(tr.head, head, sizeof tr.head);
    memcpy(tr.gl_nodes, gl, sizeof tr.gl_nodes);
    memcpy(tr.gl_weights, gl + SQS_GL_N, sizeof tr.gl_weights);
    tr.n_legs = (int)head[SQS_TR_N_LEGS];
    tr.legs = legs;
    for (int i = 0; i < n; ++i) sqs_trajectory_evaluate(&tr, t_s[i], ref + 18 * i);
    return 0;
}
