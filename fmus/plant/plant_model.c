/*
 * 6-DOF AUV plant: the equations of sqs_cosim/vehicle/dynamics.py and kinematics.py
 * (Fossen 2011), fixed-step RK4, exact handling of any communication step.
 */
#include "plant_model.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define RAD2DEG (180.0 / 3.14159265358979323846)
/* A step within this fraction of h of a multiple of h is that multiple (float noise). */
#define STEP_RELATIVE_TOLERANCE 1e-9

/* The C code indexes contiguous runs of the generated table; a reordered table must not
 * compile (C99 has no static_assert: a negative array size is the error). */
#define SPAN_CHECK(tag, first, last, n) typedef char span_check_##tag[((last) - (first) + 1 == (n)) ? 1 : -1]
SPAN_CHECK(cmd, VR_thruster_cmd_1, VR_thruster_cmd_8, PLANT_N_THRUSTERS);
SPAN_CHECK(current, VR_current_n, VR_current_d, 3);
SPAN_CHECK(state, VR_x, VR_r, PLANT_N_STATES);
SPAN_CHECK(nu_dot, VR_u_dot, VR_r_dot, PLANT_N_DOF);
SPAN_CHECK(accel, VR_accel_x, VR_accel_z, 3);
SPAN_CHECK(specific_force, VR_specific_force_x, VR_specific_force_z, 3);
SPAN_CHECK(quat, VR_q_w, VR_q_z, 4);
SPAN_CHECK(thrust, VR_thrust_1, VR_thrust_8, PLANT_N_THRUSTERS);
SPAN_CHECK(r_g, VR_x_g, VR_z_g, 3);
SPAN_CHECK(r_b, VR_x_b, VR_z_b, 3);
SPAN_CHECK(inertia, VR_I_x, VR_I_z, 3);
SPAN_CHECK(added, VR_X_udot, VR_N_rdot, PLANT_N_DOF);
SPAN_CHECK(linear, VR_X_u, VR_N_r, PLANT_N_DOF);
SPAN_CHECK(quadratic, VR_X_uu, VR_N_rr, PLANT_N_DOF);
SPAN_CHECK(tcm, VR_tcm_X_1, VR_tcm_N_8, PLANT_N_DOF * PLANT_N_THRUSTERS);
SPAN_CHECK(installed, VR_thruster_installed_1, VR_thruster_installed_8, PLANT_N_THRUSTERS);
SPAN_CHECK(state0, VR_x0, VR_r0, PLANT_N_STATES);

#define IN_SPAN(vr, first, n) ((vr) >= (unsigned int)(first) && (vr) < (unsigned int)(first) + (n))

static PlantStatus fail(PlantModel *m, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(m->message, sizeof m->message, format, args);
    va_end(args);
    return PLANT_FAILED;
}

const char *plant_var_name(unsigned int vr)
{
    return vr <= PLANT_VR_MAX ? PLANT_VARS[vr].name : "?";
}

/* ------------------------------------------------------------------ variable storage */

static double *parameter_slot(PlantParams *p, unsigned int vr)
{
    if (IN_SPAN(vr, VR_x_g, 3)) return &p->r_g[vr - VR_x_g];
    if (IN_SPAN(vr, VR_x_b, 3)) return &p->r_b[vr - VR_x_b];
    if (IN_SPAN(vr, VR_I_x, 3)) return &p->inertia[vr - VR_I_x];
    if (IN_SPAN(vr, VR_X_udot, PLANT_N_DOF)) return &p->added_mass[vr - VR_X_udot];
    if (IN_SPAN(vr, VR_X_u, PLANT_N_DOF)) return &p->linear_damping[vr - VR_X_u];
    if (IN_SPAN(vr, VR_X_uu, PLANT_N_DOF)) return &p->quadratic_damping[vr - VR_X_uu];
    if (IN_SPAN(vr, VR_tcm_X_1, PLANT_N_DOF * PLANT_N_THRUSTERS)) {
        unsigned int i = vr - VR_tcm_X_1; /* row-major: tcm_<row>_<k> */
        return &p->configuration[i / PLANT_N_THRUSTERS][i % PLANT_N_THRUSTERS];
    }
    if (IN_SPAN(vr, VR_x0, PLANT_N_STATES)) return &p->state0[vr - VR_x0];
    switch (vr) {
    case VR_mass: return &p->mass;
    case VR_weight: return &p->weight;
    case VR_buoyancy: return &p->buoyancy;
    case VR_omega_max: return &p->omega_max;
    case VR_c_th: return &p->c_th;
    case VR_internal_step: return &p->internal_step;
    default: return NULL;
    }
}

double *plant_real_slot(PlantModel *m, unsigned int vr)
{
    if (IN_SPAN(vr, VR_thruster_cmd_1, PLANT_N_THRUSTERS)) return &m->cmd[vr - VR_thruster_cmd_1];
    if (IN_SPAN(vr, VR_current_n, 3)) return &m->current_ned[vr - VR_current_n];
    if (IN_SPAN(vr, VR_x, PLANT_N_STATES)) return &m->state[vr - VR_x];
    if (IN_SPAN(vr, VR_u_dot, PLANT_N_DOF)) return &m->nu_dot[vr - VR_u_dot];
    if (IN_SPAN(vr, VR_accel_x, 3)) return &m->accel[vr - VR_accel_x];
    if (IN_SPAN(vr, VR_specific_force_x, 3)) return &m->specific_force[vr - VR_specific_force_x];
    if (IN_SPAN(vr, VR_q_w, 4)) return &m->quaternion[vr - VR_q_w];
    if (IN_SPAN(vr, VR_thrust_1, PLANT_N_THRUSTERS)) return &m->thrust[vr - VR_thrust_1];
    return parameter_slot(&m->p, vr);
}

int *plant_boolean_slot(PlantModel *m, unsigned int vr)
{
    if (IN_SPAN(vr, VR_thruster_installed_1, PLANT_N_THRUSTERS))
        return &m->p.installed[vr - VR_thruster_installed_1];
    return NULL;
}

PlantStatus plant_get_integer(const PlantModel *m, unsigned int vr, int *value)
{
    if (vr != VR_clamped_steps) return PLANT_FAILED;
    *value = m->clamped_steps;
    return PLANT_OK;
}

void plant_set_defaults(PlantModel *m)
{
    unsigned int vr;
    memset(m, 0, sizeof *m);
    for (vr = 1; vr <= PLANT_VR_MAX; vr++) {
        const PlantVarInfo *info = &PLANT_VARS[vr];
        if (info->causality != PLANT_PARAMETER && info->causality != PLANT_INPUT) continue;
        if (info->type == PLANT_REAL) {
            double *slot = plant_real_slot(m, vr);
            if (slot) *slot = info->start;
        } else if (info->type == PLANT_BOOLEAN) {
            int *slot = plant_boolean_slot(m, vr);
            if (slot) *slot = info->start != 0.0;
        }
    }
}

/* ------------------------------------------------------------------ small linear algebra */
/* (6x6 arguments are not const: C99 does not convert double[6][6] to const double[6][6].) */

/* a x b (Fossen Eq. 2.9: S(a) b = a x b). */
static void cross(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static void skew(const double a[3], double S[3][3])
{
    S[0][0] = 0.0;   S[0][1] = -a[2]; S[0][2] = a[1];
    S[1][0] = a[2];  S[1][1] = 0.0;   S[1][2] = -a[0];
    S[2][0] = -a[1]; S[2][1] = a[0];  S[2][2] = 0.0;
}

static void mat6_vec(double A[PLANT_N_DOF][PLANT_N_DOF], const double x[PLANT_N_DOF],
                     double y[PLANT_N_DOF])
{
    int i, j;
    for (i = 0; i < PLANT_N_DOF; i++) {
        y[i] = 0.0;
        for (j = 0; j < PLANT_N_DOF; j++) y[i] += A[i][j] * x[j];
    }
}

/* M = L L^T; fails when M is not positive definite. */
static int cholesky(double M[PLANT_N_DOF][PLANT_N_DOF], double L[PLANT_N_DOF][PLANT_N_DOF])
{
    int i, j, k;
    memset(L, 0, sizeof(double) * PLANT_N_DOF * PLANT_N_DOF);
    for (j = 0; j < PLANT_N_DOF; j++) {
        double d = M[j][j];
        for (k = 0; k < j; k++) d -= L[j][k] * L[j][k];
        if (!(d > 0.0)) return 0;
        L[j][j] = sqrt(d);
        for (i = j + 1; i < PLANT_N_DOF; i++) {
            double s = M[i][j];
            for (k = 0; k < j; k++) s -= L[i][k] * L[j][k];
            L[i][j] = s / L[j][j];
        }
    }
    return 1;
}

/* Solve L L^T x = b by forward then back substitution. */
static void cholesky_solve(double L[PLANT_N_DOF][PLANT_N_DOF], const double b[PLANT_N_DOF],
                           double x[PLANT_N_DOF])
{
    double y[PLANT_N_DOF];
    int i, k;
    for (i = 0; i < PLANT_N_DOF; i++) {
        double s = b[i];
        for (k = 0; k < i; k++) s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (i = PLANT_N_DOF - 1; i >= 0; i--) {
        double s = y[i];
        for (k = i + 1; k < PLANT_N_DOF; k++) s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
}

/* M^-1 column by column from the Cholesky factor, once: the derivative then multiplies
 * (36 products) instead of substituting (36 products and 12 divisions) 40 times a step. */
static void invert_mass_matrix(PlantModel *m)
{
    int i, j;
    for (j = 0; j < PLANT_N_DOF; j++) {
        double unit[PLANT_N_DOF] = {0.0}, column[PLANT_N_DOF];
        unit[j] = 1.0;
        cholesky_solve(m->L, unit, column);
        for (i = 0; i < PLANT_N_DOF; i++) m->M_inv[i][j] = column[i];
    }
}

/* ------------------------------------------------------------------ model terms */

/* M_RB about the CO with r_g coupling (Fossen Eq. 3.44); M_A = -diag(added) (Eq. 6.88). */
static void build_mass_matrices(PlantModel *m)
{
    const PlantParams *p = &m->p;
    double S[3][3];
    int i, j;
    memset(m->M_RB, 0, sizeof m->M_RB);
    memset(m->M_A, 0, sizeof m->M_A);
    skew(p->r_g, S);
    for (i = 0; i < 3; i++) {
        m->M_RB[i][i] = p->mass;
        m->M_RB[i + 3][i + 3] = p->inertia[i];
        for (j = 0; j < 3; j++) {
            m->M_RB[i][j + 3] = -p->mass * S[i][j];
            m->M_RB[i + 3][j] = p->mass * S[i][j];
        }
    }
    for (i = 0; i < PLANT_N_DOF; i++) m->M_A[i][i] = m->M_A_diag[i] = -p->added_mass[i];
    for (i = 0; i < PLANT_N_DOF; i++)
        for (j = 0; j < PLANT_N_DOF; j++) m->M[i][j] = m->M_RB[i][j] + m->M_A[i][j];
}

/* C(nu) nu for the skew-symmetric C of a symmetric mass matrix M (Fossen Thm 3.2, Eq. 3.46)
 * from the momentum M nu = [a; b] (a = M11 v1 + M12 v2, b = M21 v1 + M22 v2):
 * C nu = [-S(a) v2; -S(a) v1 - S(b) v2]. */
static void coriolis_from_momentum(const double Mnu[PLANT_N_DOF], const double nu[PLANT_N_DOF],
                                   double out[PLANT_N_DOF])
{
    double a_v1[3], a_v2[3], b_v2[3];
    int i;
    cross(Mnu, nu + 3, a_v2);
    cross(Mnu, nu, a_v1);
    cross(Mnu + 3, nu + 3, b_v2);
    for (i = 0; i < 3; i++) {
        out[i] = -a_v2[i];
        out[i + 3] = -a_v1[i] - b_v2[i];
    }
}

/* C(nu) nu for a full mass matrix (the rigid body's M_RB). */
static void coriolis_times(double M[PLANT_N_DOF][PLANT_N_DOF], const double nu[PLANT_N_DOF],
                           double out[PLANT_N_DOF])
{
    double Mnu[PLANT_N_DOF];
    mat6_vec(M, nu, Mnu);
    coriolis_from_momentum(Mnu, nu, out);
}

/* C(nu) nu for a diagonal mass matrix diag(d) (the added mass M_A). */
static void coriolis_diagonal_times(const double d[PLANT_N_DOF], const double nu[PLANT_N_DOF],
                                    double out[PLANT_N_DOF])
{
    double Mnu[PLANT_N_DOF];
    int i;
    for (i = 0; i < PLANT_N_DOF; i++) Mnu[i] = d[i] * nu[i];
    coriolis_from_momentum(Mnu, nu, out);
}

/* Sines and cosines of the Euler angles, computed once per derivative evaluation: the
 * rotation, the Euler-rate matrix and the restoring forces all need them. */
typedef struct {
    double cphi, sphi, cth, sth, cpsi, spsi;
} EulerTrig;

static EulerTrig euler_trig(const double eta[PLANT_N_DOF])
{
    EulerTrig t;
    t.cphi = cos(eta[3]); t.sphi = sin(eta[3]);
    t.cth = cos(eta[4]);  t.sth = sin(eta[4]);
    t.cpsi = cos(eta[5]); t.spsi = sin(eta[5]);
    return t;
}

/* R_b^n(Theta), 3-2-1 Euler angles (Fossen Eq. 2.18). */
static void rotation(const EulerTrig *t, double R[3][3])
{
    R[0][0] = t->cpsi * t->cth;
    R[0][1] = -t->spsi * t->cphi + t->cpsi * t->sth * t->sphi;
    R[0][2] = t->spsi * t->sphi + t->cpsi * t->cphi * t->sth;
    R[1][0] = t->spsi * t->cth;
    R[1][1] = t->cpsi * t->cphi + t->sphi * t->sth * t->spsi;
    R[1][2] = -t->cpsi * t->sphi + t->sth * t->spsi * t->cphi;
    R[2][0] = -t->sth;
    R[2][1] = t->cth * t->sphi;
    R[2][2] = t->cth * t->cphi;
}

/* g(eta): weight W at r_g, buoyancy B at r_b (Fossen Eq. 4.6). */
static void restoring(const PlantParams *p, const EulerTrig *t, double g[PLANT_N_DOF])
{
    double W = p->weight, B = p->buoyancy;
    double xg = p->r_g[0], yg = p->r_g[1], zg = p->r_g[2];
    double xb = p->r_b[0], yb = p->r_b[1], zb = p->r_b[2];
    double cphi = t->cphi, sphi = t->sphi, cth = t->cth, sth = t->sth;
    g[0] = (W - B) * sth;
    g[1] = -(W - B) * cth * sphi;
    g[2] = -(W - B) * cth * cphi;
    g[3] = -(yg * W - yb * B) * cth * cphi + (zg * W - zb * B) * cth * sphi;
    g[4] = (zg * W - zb * B) * sth + (xg * W - xb * B) * cth * cphi;
    g[5] = -(xg * W - xb * B) * cth * sphi - (yg * W - yb * B) * sth;
}

static PlantStatus check_pitch(PlantModel *m, double theta, double cos_theta)
{
    if (fabs(cos_theta) < sin(PLANT_PITCH_SINGULARITY_MARGIN_RAD))
        return fail(m, "pitch theta=%.4f deg within %g deg of +-90 deg (Euler singularity)",
                    theta * RAD2DEG, PLANT_PITCH_SINGULARITY_MARGIN_RAD * RAD2DEG);
    return PLANT_OK;
}

/* d/dt [eta; nu] = [J(eta) nu; M^-1 (tau - n(eta, nu))] (Fossen Eq. 2.40 and the model above).
 * The current is constant in NED, so nu_c_dot = [-omega x v_c_body; 0] (Fossen Eq. 10.5). */
static PlantStatus derivative(PlantModel *m, const double tau[PLANT_N_DOF],
                              const double s[PLANT_N_STATES], double ds[PLANT_N_STATES])
{
    const PlantParams *p = &m->p;
    const double *eta = s, *nu = s + PLANT_N_DOF;
    double R[3][3], nu_c[3] = {0.0, 0.0, 0.0}, nu_r[PLANT_N_DOF], nu_c_dot[PLANT_N_DOF];
    double c_rb[PLANT_N_DOF], c_a[PLANT_N_DOF], g[PLANT_N_DOF], current_term[PLANT_N_DOF];
    double rhs[PLANT_N_DOF];
    const EulerTrig t = euler_trig(eta);
    const double inv_cth = 1.0 / t.cth, tth = t.sth * inv_cth;
    int i, j;

    if (check_pitch(m, eta[4], t.cth) != PLANT_OK) return PLANT_FAILED;
    rotation(&t, R);

    /* eta_dot = J(eta) nu: R v1 and T(Theta) omega (Fossen Eq. 2.28). */
    for (i = 0; i < 3; i++) ds[i] = R[i][0] * nu[0] + R[i][1] * nu[1] + R[i][2] * nu[2];
    ds[3] = nu[3] + t.sphi * tth * nu[4] + t.cphi * tth * nu[5];
    ds[4] = t.cphi * nu[4] - t.sphi * nu[5];
    ds[5] = t.sphi * inv_cth * nu[4] + t.cphi * inv_cth * nu[5];

    /* nu_c = R^T v_c, nu_r = nu - nu_c. */
    for (i = 0; i < 3; i++)
        nu_c[i] = R[0][i] * m->current_ned[0] + R[1][i] * m->current_ned[1] + R[2][i] * m->current_ned[2];
    for (i = 0; i < PLANT_N_DOF; i++) nu_r[i] = nu[i] - (i < 3 ? nu_c[i] : 0.0);
    for (i = 0; i < PLANT_N_DOF; i++) nu_c_dot[i] = 0.0;
    cross(nu + 3, nu_c, nu_c_dot);
    for (i = 0; i < 3; i++) nu_c_dot[i] = -nu_c_dot[i];

    coriolis_times(m->M_RB, nu, c_rb);
    coriolis_diagonal_times(m->M_A_diag, nu_r, c_a);
    restoring(p, &t, g);
    for (i = 0; i < PLANT_N_DOF; i++) current_term[i] = m->M_A_diag[i] * nu_c_dot[i];
    for (j = 0; j < PLANT_N_DOF; j++) {
        /* D(nu_r) = -diag(linear) - diag(quadratic)|nu_r| (Fossen Eq. 6.95 ff., diagonal). */
        double d = (-p->linear_damping[j] - p->quadratic_damping[j] * fabs(nu_r[j])) * nu_r[j];
        double n = c_rb[j] + c_a[j] + d + g[j] + current_term[j];
        rhs[j] = tau[j] - n;
    }
    mat6_vec(m->M_inv, rhs, ds + PLANT_N_DOF);
    return PLANT_OK;
}

/* A state that is NaN or infinite after a step fails it, naming the state (its value reference
 * name): the velocities nu first, since the positions and angles only integrate them. */
static PlantStatus check_finite_state(PlantModel *m, const double next[PLANT_N_STATES], double t)
{
    int k, i;
    for (k = 0; k < PLANT_N_STATES; k++) {
        i = (k + PLANT_N_DOF) % PLANT_N_STATES; /* u .. r, then x .. psi */
        if (!isfinite(next[i]))
            return fail(m, "state '%s' became non-finite (%s) at t = %.10g", plant_var_name(VR_x + i),
                        isnan(next[i]) ? "NaN" : (next[i] > 0 ? "+inf" : "-inf"), t);
    }
    return PLANT_OK;
}

/* One classical RK4 step of size dt with tau held constant. The state is left as it was when
 * the step fails (the pitch singularity, a non-finite result). */
static PlantStatus rk4_step(PlantModel *m, const double tau[PLANT_N_DOF], double dt)
{
    double k1[PLANT_N_STATES], k2[PLANT_N_STATES], k3[PLANT_N_STATES], k4[PLANT_N_STATES];
    double tmp[PLANT_N_STATES];
    double *x = m->state;
    int i;
    if (derivative(m, tau, x, k1)) return PLANT_FAILED;
    for (i = 0; i < PLANT_N_STATES; i++) tmp[i] = x[i] + 0.5 * dt * k1[i];
    if (derivative(m, tau, tmp, k2)) return PLANT_FAILED;
    for (i = 0; i < PLANT_N_STATES; i++) tmp[i] = x[i] + 0.5 * dt * k2[i];
    if (derivative(m, tau, tmp, k3)) return PLANT_FAILED;
    for (i = 0; i < PLANT_N_STATES; i++) tmp[i] = x[i] + dt * k3[i];
    if (derivative(m, tau, tmp, k4)) return PLANT_FAILED;
    for (i = 0; i < PLANT_N_STATES; i++)
        tmp[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (check_finite_state(m, tmp, plant_time(m) + dt)) return PLANT_FAILED;
    memcpy(x, tmp, sizeof tmp);
    return PLANT_OK;
}

/* Thrusts F_k = c_th Omega |Omega|, Omega = clamp(cmd, -1, 1) omega_max, and tau = T F.
 * Returns 1 when an installed thruster's command was outside [-1, 1]. */
static int thrusts_and_tau(PlantModel *m, double tau[PLANT_N_DOF])
{
    const PlantParams *p = &m->p;
    int i, k, clamped = 0;
    for (k = 0; k < PLANT_N_THRUSTERS; k++) {
        double c = m->cmd[k], omega;
        if (!p->installed[k]) {
            m->thrust[k] = 0.0;
            continue;
        }
        if (c > 1.0) { c = 1.0; clamped = 1; }
        if (c < -1.0) { c = -1.0; clamped = 1; }
        omega = c * p->omega_max;
        m->thrust[k] = p->c_th * omega * fabs(omega);
    }
    for (i = 0; i < PLANT_N_DOF; i++) {
        tau[i] = 0.0;
        for (k = 0; k < PLANT_N_THRUSTERS; k++) tau[i] += p->configuration[i][k] * m->thrust[k];
    }
    return clamped;
}

/* Unit quaternion [w, x, y, z] of R_b^n(Theta), w >= 0 (as kinematics.euler_to_quaternion). */
static void euler_to_quaternion(const double eta[PLANT_N_DOF], double q[4])
{
    double c1 = cos(eta[5] / 2), s1 = sin(eta[5] / 2);
    double c2 = cos(eta[4] / 2), s2 = sin(eta[4] / 2);
    double c3 = cos(eta[3] / 2), s3 = sin(eta[3] / 2);
    int i;
    q[0] = c1 * c2 * c3 + s1 * s2 * s3;
    q[1] = c1 * c2 * s3 - s1 * s2 * c3;
    q[2] = c1 * s2 * c3 + s1 * c2 * s3;
    q[3] = s1 * c2 * c3 - c1 * s2 * s3;
    if (q[0] < 0.0)
        for (i = 0; i < 4; i++) q[i] = -q[i];
}

/* The body origin's acceleration relative to NED in body axes, v_dot + omega x v (the body-
 * frame form of d/dt R v, Fossen Eq. 2.39), and what an accelerometer there reads: that minus
 * gravity, g R^T e_z = g [-s theta, c theta s phi, c theta c phi]. With g ArduPilot's
 * GRAVITY_MSS, level at rest reads [0, 0, -9.80665], the reaction holding the vehicle up: what
 * ArduPilot SITL's JSON link takes as imu.accel_body (libraries/SITL/SIM_JSON.cpp). Outputs
 * only: nothing here feeds back into the state. */
static void accelerometer(PlantModel *m)
{
    const double *eta = m->state, *nu = m->state + PLANT_N_DOF;
    const double g = PLANT_STANDARD_GRAVITY_M_S2, cth = cos(eta[4]);
    const double gravity[3] = {-g * sin(eta[4]), g * cth * sin(eta[3]), g * cth * cos(eta[3])};
    double transport[3];
    int i;
    cross(nu + 3, nu, transport);
    for (i = 0; i < 3; i++) {
        m->accel[i] = m->nu_dot[i] + transport[i];
        m->specific_force[i] = m->accel[i] - gravity[i];
    }
}

/* nu_dot = f at the current state with the step's tau, and the attitude quaternion. */
static PlantStatus compute_outputs(PlantModel *m, const double tau[PLANT_N_DOF])
{
    double ds[PLANT_N_STATES];
    if (derivative(m, tau, m->state, ds)) return PLANT_FAILED;
    memcpy(m->nu_dot, ds + PLANT_N_DOF, sizeof m->nu_dot);
    accelerometer(m);
    euler_to_quaternion(m->state, m->quaternion);
    return PLANT_OK;
}

/* ------------------------------------------------------------------ validation */

static PlantStatus check_finite_parameters(PlantModel *m)
{
    unsigned int vr;
    for (vr = 1; vr <= PLANT_VR_MAX; vr++) {
        double *slot;
        if (PLANT_VARS[vr].causality != PLANT_PARAMETER || PLANT_VARS[vr].type != PLANT_REAL) continue;
        slot = parameter_slot(&m->p, vr);
        if (slot && !isfinite(*slot))
            return fail(m, "parameter %s is %s; every parameter must be finite", PLANT_VARS[vr].name,
                        isnan(*slot) ? "NaN" : "infinite");
    }
    return PLANT_OK;
}

static PlantStatus check_positive(PlantModel *m, unsigned int vr)
{
    double value = *parameter_slot(&m->p, vr);
    if (!(value > 0.0)) return fail(m, "parameter %s = %g must be > 0", plant_var_name(vr), value);
    return PLANT_OK;
}

static PlantStatus check_damping(PlantModel *m, unsigned int first)
{
    unsigned int i;
    for (i = 0; i < PLANT_N_DOF; i++) {
        double value = *parameter_slot(&m->p, first + i);
        if (value > 0.0)
            return fail(m, "parameter %s = %g would add energy; damping derivatives must be <= 0 "
                        "(Fossen's sign convention)", plant_var_name(first + i), value);
    }
    return PLANT_OK;
}

PlantStatus plant_validate(PlantModel *m)
{
    static const unsigned int positive[] = {
        VR_mass, VR_weight, VR_buoyancy, VR_I_x, VR_I_y, VR_I_z, VR_internal_step, VR_omega_max, VR_c_th,
    };
    size_t i;
    if (check_finite_parameters(m)) return PLANT_FAILED;
    for (i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (check_positive(m, positive[i])) return PLANT_FAILED;
    if (m->p.internal_step < PLANT_MIN_INTERNAL_STEP_S)
        return fail(m, "parameter internal_step = %g s is below its minimum %g s (the step would take "
                    "too many substeps to end)", m->p.internal_step, PLANT_MIN_INTERNAL_STEP_S);
    if (check_damping(m, VR_X_u) || check_damping(m, VR_X_uu)) return PLANT_FAILED;
    build_mass_matrices(m);
    if (!cholesky(m->M, m->L))
        return fail(m, "mass matrix M = M_RB + M_A is not positive definite; check the added-mass "
                    "parameters X_udot..N_rdot (Fossen sign: <= 0), mass, inertia and x_g, y_g, z_g");
    invert_mass_matrix(m);
    if (check_pitch(m, m->p.state0[4], cos(m->p.state0[4]))) {
        char reason[PLANT_MESSAGE_SIZE];
        memcpy(reason, m->message, sizeof reason);
        return fail(m, "parameter theta0: %s", reason);
    }
    return PLANT_OK;
}

/* ------------------------------------------------------------------ stepping */

PlantStatus plant_initialize(PlantModel *m, double start_time)
{
    double tau[PLANT_N_DOF];
    if (plant_validate(m)) return PLANT_FAILED;
    memcpy(m->state, m->p.state0, sizeof m->state);
    m->start_time = start_time;
    m->n_steps = 0;
    m->partial_s = 0.0;
    m->clamped_steps = 0;
    thrusts_and_tau(m, tau);
    return compute_outputs(m, tau);
}

double plant_time(const PlantModel *m)
{
    return m->start_time + (double)m->n_steps * m->p.internal_step + m->partial_s;
}

static PlantStatus check_inputs(PlantModel *m)
{
    unsigned int vr;
    for (vr = 1; vr <= PLANT_VR_MAX; vr++) {
        double value;
        if (PLANT_VARS[vr].causality != PLANT_INPUT || PLANT_VARS[vr].type != PLANT_REAL) continue;
        value = *plant_real_slot(m, vr);
        if (!isfinite(value))
            return fail(m, "input %s is %s", PLANT_VARS[vr].name,
                        isnan(value) ? "NaN" : (value > 0 ? "+inf" : "-inf"));
    }
    return PLANT_OK;
}

PlantStatus plant_advance(PlantModel *m, double step_size)
{
    const double h = m->p.internal_step;
    double tau[PLANT_N_DOF], n_full, rest;
    long long i, n;

    if (!(step_size > 0.0) || !isfinite(step_size))
        return fail(m, "communication step size %g must be positive and finite", step_size);
    if (check_inputs(m)) return PLANT_FAILED;
    if (thrusts_and_tau(m, tau)) m->clamped_steps++;

    /* floor(step/h) full steps; a remainder within float noise of 0 or h is absorbed. */
    n_full = floor(step_size / h);
    rest = step_size - n_full * h;
    if (rest > h * (1.0 - STEP_RELATIVE_TOLERANCE)) {
        n_full += 1.0;
        rest = step_size - n_full * h;
    }
    if (fabs(rest) <= h * STEP_RELATIVE_TOLERANCE) rest = 0.0;
    n = (long long)n_full;

    for (i = 0; i < n; i++) {
        if (rk4_step(m, tau, h)) return PLANT_FAILED;
        m->n_steps++;
    }
    if (rest > 0.0) {
        if (rk4_step(m, tau, rest)) return PLANT_FAILED;
        m->partial_s += rest;
    }
    return compute_outputs(m, tau);
}
