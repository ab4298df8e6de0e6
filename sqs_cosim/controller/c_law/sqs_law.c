/* The SQS-adaptive law's step (see sqs_law.h). Equation numbers are the paper's; R, T and
 * T^-1 are Fossen's (2011) Eqs. 2.18, 2.28 and 2.29. The order of operations follows
 * law.py closely enough that the two agree to ~1e-12 (tests/test_controller_law.py). */
#include "sqs_law.h"

#include <math.h>

#define PI 3.14159265358979323846
#define TWO_PI (2.0 * PI)

__attribute__((visibility("default"))) void sqs_law_layout(int sizes[3]) {
    sizes[0] = (int)sizeof(SqsLaw);
    sizes[1] = (int)sizeof(SqsLawState);
    sizes[2] = SQS_OUT_SIZE;
}

/* Python's (x + pi) % (2 pi) - pi: the result takes the divisor's sign, so [-pi, pi). */
static double wrap_angle(double x) {
    double m = fmod(x + PI, TWO_PI);
    if (m != 0.0) {
        if (m < 0.0) m += TWO_PI;
    } else {
        m = 0.0;
    }
    return m - PI;
}

static void mat6_vec(const double *a, const double x[6], double y[6]) {
    for (int i = 0; i < 6; ++i) {
        double s = 0.0;
        for (int j = 0; j < 6; ++j) s += a[6 * i + j] * x[j];
        y[i] = s;
    }
}

static void mat6_t_vec(const double *a, const double x[6], double y[6]) {
    for (int i = 0; i < 6; ++i) {
        double s = 0.0;
        for (int j = 0; j < 6; ++j) s += a[6 * j + i] * x[j];
        y[i] = s;
    }
}

/* Euler-angle kinematics at one attitude, from one set of sines and cosines. */
typedef struct {
    double cphi, sphi, cth, sth;
    double r[9];                  /* R, row-major */
    double t01, t02, t21, t22;    /* T's non-trivial entries (t00 = 1, t11 = cphi, t12 = -sphi) */
    double ti12, ti22;            /* T^-1's (ti00 = 1, ti02 = -sth, ti11 = cphi, ti21 = -sphi) */
} Kinematics;

static void kinematics(double phi, double th, double psi, Kinematics *k) {
    double cpsi = cos(psi), spsi = sin(psi);
    double tth = tan(th);
    k->cphi = cos(phi);
    k->sphi = sin(phi);
    k->cth = cos(th);
    k->sth = sin(th);
    double cphi = k->cphi, sphi = k->sphi, cth = k->cth, sth = k->sth;
    k->r[0] = cpsi * cth;
    k->r[1] = -spsi * cphi + cpsi * sth * sphi;
    k->r[2] = spsi * sphi + cpsi * cphi * sth;
    k->r[3] = spsi * cth;
    k->r[4] = cpsi * cphi + sphi * sth * spsi;
    k->r[5] = -cpsi * sphi + sth * spsi * cphi;
    k->r[6] = -sth;
    k->r[7] = cth * sphi;
    k->r[8] = cth * cphi;
    k->t01 = sphi * tth;
    k->t02 = cphi * tth;
    k->t21 = sphi / cth;
    k->t22 = cphi / cth;
    k->ti12 = cth * sphi;
    k->ti22 = cth * cphi;
}

/* y = J x (eta-space from body-space). */
static void j_times(const Kinematics *k, const double x[6], double y[6]) {
    const double *r = k->r;
    y[0] = r[0] * x[0] + r[1] * x[1] + r[2] * x[2];
    y[1] = r[3] * x[0] + r[4] * x[1] + r[5] * x[2];
    y[2] = r[6] * x[0] + r[7] * x[1] + r[8] * x[2];
    y[3] = x[3] + k->t01 * x[4] + k->t02 * x[5];
    y[4] = k->cphi * x[4] - k->sphi * x[5];
    y[5] = k->t21 * x[4] + k->t22 * x[5];
}

/* y = J^-1 x = [R^T x_lin; T^-1 x_ang]. */
static void j_inv_times(const Kinematics *k, const double x[6], double y[6]) {
    const double *r = k->r;
    y[0] = r[0] * x[0] + r[3] * x[1] + r[6] * x[2];
    y[1] = r[1] * x[0] + r[4] * x[1] + r[7] * x[2];
    y[2] = r[2] * x[0] + r[5] * x[1] + r[8] * x[2];
    y[3] = x[3] - k->sth * x[5];
    y[4] = k->cphi * x[4] + k->ti12 * x[5];
    y[5] = -k->sphi * x[4] + k->ti22 * x[5];
}

/* y = J^T x. */
static void j_t_times(const Kinematics *k, const double x[6], double y[6]) {
    const double *r = k->r;
    y[0] = r[0] * x[0] + r[3] * x[1] + r[6] * x[2];
    y[1] = r[1] * x[0] + r[4] * x[1] + r[7] * x[2];
    y[2] = r[2] * x[0] + r[5] * x[1] + r[8] * x[2];
    y[3] = x[3];
    y[4] = k->t01 * x[3] + k->cphi * x[4] + k->t21 * x[5];
    y[5] = k->t02 * x[3] - k->sphi * x[4] + k->t22 * x[5];
}

/* nu_dot = J^-1 (eta_ddot_r - J_dot nu), J_dot nu = [R (omega x v); T_dot omega]: the
 * regressor's acceleration from the reference (DESIGN choice, law.py's "reference"). */
static void reference_acceleration(const Kinematics *k, const double nu[6], const double eta_dot[6],
                                   const double eta_ddot_r[6], double nu_dot[6]) {
    double u = nu[0], v = nu[1], w = nu[2], p = nu[3], q = nu[4], r = nu[5];
    double phid = eta_dot[3], thd = eta_dot[4];
    double cphi = k->cphi, sphi = k->sphi, cth = k->cth, sth = k->sth;
    double c[3] = {q * w - r * v, r * u - p * w, p * v - q * u};
    double sec2 = 1.0 / (cth * cth);
    double sth_cth = sth / cth;
    double d01 = cphi * phid * sth_cth + sphi * sec2 * thd;
    double d02 = -sphi * phid * sth_cth + cphi * sec2 * thd;
    double d11 = -sphi * phid;
    double d12 = -cphi * phid;
    double d21 = cphi * phid / cth + sphi * sth * sec2 * thd;
    double d22 = -sphi * phid / cth + cphi * sth * sec2 * thd;
    const double *rr = k->r;
    double b[6];
    b[0] = eta_ddot_r[0] - (rr[0] * c[0] + rr[1] * c[1] + rr[2] * c[2]);
    b[1] = eta_ddot_r[1] - (rr[3] * c[0] + rr[4] * c[1] + rr[5] * c[2]);
    b[2] = eta_ddot_r[2] - (rr[6] * c[0] + rr[7] * c[1] + rr[8] * c[2]);
    b[3] = eta_ddot_r[3] - (d01 * q + d02 * r);
    b[4] = eta_ddot_r[4] - (d11 * q + d12 * r);
    b[5] = eta_ddot_r[5] - (d21 * q + d22 * r);
    j_inv_times(k, b, nu_dot);
}

/* f = Phi(nu, nu_dot) Theta (regressor.py's Phi, its sparsity written out). */
static void regressor_times(const double nu[6], const double a[6], const double th[18], double f[6]) {
    double u = nu[0], v = nu[1], w = nu[2], p = nu[3], q = nu[4], r = nu[5];
    const double *m = th, *l = th + 6, *kq = th + 12;
    double au = u * m[0], av = v * m[1], aw = w * m[2];
    double bp = p * m[3], bq = q * m[4], br = r * m[5];
    f[0] = -(q * aw - r * av) - a[0] * m[0] - u * l[0] - fabs(u) * u * kq[0];
    f[1] = -(r * au - p * aw) - a[1] * m[1] - v * l[1] - fabs(v) * v * kq[1];
    f[2] = -(p * av - q * au) - a[2] * m[2] - w * l[2] - fabs(w) * w * kq[2];
    f[3] = -(v * aw - w * av) - (q * br - r * bq) - a[3] * m[3] - p * l[3] - fabs(p) * p * kq[3];
    f[4] = -(w * au - u * aw) - (r * bp - p * br) - a[4] * m[4] - q * l[4] - fabs(q) * q * kq[4];
    f[5] = -(u * av - v * au) - (p * bq - q * bp) - a[5] * m[5] - r * l[5] - fabs(r) * r * kq[5];
}

/* y = Phi(nu, nu_dot)^T h (18). */
static void regressor_t_times(const double nu[6], const double a[6], const double h[6], double y[18]) {
    double u = nu[0], v = nu[1], w = nu[2], p = nu[3], q = nu[4], r = nu[5];
    y[0] = u * ((q * h[2] - r * h[1]) + (v * h[5] - w * h[4])) - a[0] * h[0];
    y[1] = v * ((r * h[0] - p * h[2]) + (w * h[3] - u * h[5])) - a[1] * h[1];
    y[2] = w * ((p * h[1] - q * h[0]) + (u * h[4] - v * h[3])) - a[2] * h[2];
    y[3] = p * (q * h[5] - r * h[4]) - a[3] * h[3];
    y[4] = q * (r * h[3] - p * h[5]) - a[4] * h[4];
    y[5] = r * (p * h[4] - q * h[3]) - a[5] * h[5];
    for (int i = 0; i < 6; ++i) {
        y[6 + i] = -nu[i] * h[i];
        y[12 + i] = -fabs(nu[i]) * nu[i] * h[i];
    }
}

static int interval_index(const SqsLaw *law, double t_s) {
    double x = floor((t_s - law->t0_s) / law->spacing_s + law->interval_tolerance);
    if (!(x > 0.0)) return 0;  /* also NaN: the first point */
    if (x > (double)(law->n_points - 1)) return law->n_points - 1;
    return (int)x;
}

/* Actuation: tau = M0 J^-1 tau_breve, thrusts by the allocation, commands by the inverse
 * thrust curve sign(F) sqrt(|F| / F_max), saturated. Returns the number saturated. */
static int actuate(const SqsLaw *law, const Kinematics *k, const double tau_breve[6], double *out) {
    double body[6];
    j_inv_times(k, tau_breve, body);
    double *tau_body = out + SQS_OUT_TAU_BODY;
    mat6_vec(law->mass, body, tau_body);
    double *commands = out + SQS_OUT_COMMANDS, *thrust = out + SQS_OUT_THRUST;
    for (int s = 0; s < SQS_N_SLOTS; ++s) commands[s] = thrust[s] = 0.0;
    int n_saturated = 0;
    for (int t = 0; t < law->n_installed; ++t) {
        const double *row = law->alloc + 6 * t;
        double demand = 0.0;
        for (int j = 0; j < 6; ++j) demand += row[j] * tau_body[j];
        double raw = sqrt(fabs(demand) / law->max_thrust_n);
        if (raw > 1.0) {
            ++n_saturated;
            raw = 1.0;
        }
        if (demand < 0.0) raw = -raw;
        else if (demand == 0.0) raw = 0.0;
        int slot = law->slots[t];
        commands[slot] = raw;
        double omega = raw * law->omega_max_rad_s;
        thrust[slot] = law->c_th_n_s2 * omega * fabs(omega);
    }
    return n_saturated;
}

__attribute__((visibility("default")))
int sqs_law_step(const SqsLaw *law, SqsLawState *state, double t_s, const double eta[6],
                 const double nu[6], const double ref[18], double out[SQS_OUT_SIZE]) {
    if (fabs(cos(eta[4])) < law->sin_pitch_margin) return SQS_LAW_SINGULAR_PITCH;
    Kinematics k;
    kinematics(eta[3], eta[4], eta[5], &k);
    const double *eta_r = ref, *eta_dot_r = ref + 6, *eta_ddot_r = ref + 12;
    double eta_dot[6];
    j_times(&k, nu, eta_dot);

    /* Tracking errors xi_err = xi_r - xi, angles wrapped (law.tracking_errors). */
    double xi_err[12];
    for (int i = 0; i < 3; ++i) xi_err[i] = eta_r[i] - eta[i];
    for (int i = 3; i < 6; ++i) xi_err[i] = wrap_angle(eta_r[i] - eta[i]);
    for (int i = 0; i < 6; ++i) xi_err[6 + i] = eta_dot_r[i] - eta_dot[i];

    /* Eq. 24: tau_ff = delta eta_ddot_r - [A21 A22] delta xi_r, against nominal point i. */
    int n = interval_index(law, t_s);
    const double *xi_i = law->xi_r + 12 * n, *eta_ddot_i = law->eta_ddot_r + 6 * n;
    const double *a2 = law->a2 + 72 * n;
    double d_xi[12];
    for (int i = 0; i < 6; ++i) {
        d_xi[i] = eta_r[i] - xi_i[i];
        d_xi[6 + i] = eta_dot_r[i] - xi_i[6 + i];
    }
    double *tau_ff = out + SQS_OUT_TAU_FF;
    for (int i = 0; i < 6; ++i) {
        double s = 0.0;
        for (int j = 0; j < 12; ++j) s += a2[12 * i + j] * d_xi[j];
        tau_ff[i] = (eta_ddot_r[i] - eta_ddot_i[i]) - s;
    }

    /* s = B^T W^-1 xi_err (the last six rows of W^-1 xi_err), V1 = xi_err^T W^-1 xi_err. */
    double w_xi[12], v1 = 0.0;
    for (int i = 0; i < 12; ++i) {
        double s = 0.0;
        for (int j = 0; j < 12; ++j) s += law->w_inv[12 * i + j] * xi_err[j];
        w_xi[i] = s;
        v1 += xi_err[i] * s;
    }
    const double *s_vec = w_xi + 6;
    double *tau_fb = out + SQS_OUT_TAU_FB;
    for (int i = 0; i < 6; ++i) tau_fb[i] = law->half_gamma * s_vec[i];

    /* The regressor's acceleration (law.regressor_acceleration). */
    double nu_dot[6];
    if (law->measured_acceleration && state->has_nu_prev) {
        for (int i = 0; i < 6; ++i) nu_dot[i] = (nu[i] - state->nu_prev[i]) / law->dt_s;
    } else {
        reference_acceleration(&k, nu, eta_dot, eta_ddot_r, nu_dot);
    }

    /* tau_Theta = J M0^-1 Phi Theta_hat (Eq. 44, Y = J M0^-1 Phi). */
    const double *theta = state->theta_hat;
    double f[6], g[6];
    regressor_times(nu, nu_dot, theta, f);
    mat6_vec(law->mass_inv, f, g);
    double *tau_theta = out + SQS_OUT_TAU_THETA;
    j_times(&k, g, tau_theta);

    /* Eq. 40: tau_breve = tau_r + tau_ff + tau_fb + tau_Theta. */
    const double *tau_r = law->tau_r + 6 * n;
    double *tau_breve = out + SQS_OUT_TAU_BREVE;
    for (int i = 0; i < 6; ++i) {
        out[SQS_OUT_TAU_R + i] = tau_r[i];
        tau_breve[i] = tau_r[i] + tau_ff[i] + tau_fb[i] + tau_theta[i];
    }

    /* Eq. 42 by Euler over dt: Theta_hat += dt Gamma Y^T s, Y^T s = Phi^T M0^-T J^T s. */
    double js[6], h[6], phi_t_h[18];
    j_t_times(&k, s_vec, js);
    mat6_t_vec(law->mass_inv, js, h);
    regressor_t_times(nu, nu_dot, h, phi_t_h);

    int n_saturated = actuate(law, &k, tau_breve, out);

    for (int i = 0; i < 6; ++i) {
        out[SQS_OUT_ETA_ERR + i] = xi_err[i];
        out[SQS_OUT_ETA_DOT_ERR + i] = xi_err[6 + i];
    }
    for (int i = 0; i < SQS_N_THETA; ++i) out[SQS_OUT_THETA_USED + i] = theta[i];
    out[SQS_OUT_V1] = v1;
    out[SQS_OUT_N_SATURATED] = (double)n_saturated;
    out[SQS_OUT_INTERVAL] = (double)n;

    if (!(n_saturated && law->freeze_on_saturation)) {
        for (int i = 0; i < SQS_N_THETA; ++i) {
            double next = theta[i] + law->dt_gain[i] * phi_t_h[i];
            if (law->projects) {  /* the box projection (controller.py's docstring) */
                if (next < law->theta_lower[i]) next = law->theta_lower[i];
                else if (next > law->theta_upper[i]) next = law->theta_upper[i];
            }
            state->theta_hat[i] = next;
        }
    }
    for (int i = 0; i < 6; ++i) state->nu_prev[i] = nu[i];
    state->has_nu_prev = 1;
    return SQS_LAW_OK;
}
