/* Physics of the Reis V15 plant: rigid-body dynamics of links 1-3 (RNEA),
 * motor-side drive equations with the servo amplifiers' velocity loop,
 * friction with stiction, brakes, energy accounting. See README.md here. */
#include <math.h>
#include <string.h>
#include <stdio.h>

#include "v15_model.h"

#define R(name) (m->r[VR_##name])

/* ---------- small linear algebra ---------- */

static void mat_vec(const double A[3][3], const double x[3], double y[3]) {
    for (int i = 0; i < 3; i++) y[i] = A[i][0] * x[0] + A[i][1] * x[1] + A[i][2] * x[2];
}

static void mat_t_vec(const double A[3][3], const double x[3], double y[3]) {
    for (int i = 0; i < 3; i++) y[i] = A[0][i] * x[0] + A[1][i] * x[1] + A[2][i] * x[2];
}

static void cross(const double a[3], const double b[3], double c[3]) {
    double c0 = a[1] * b[2] - a[2] * b[1];
    double c1 = a[2] * b[0] - a[0] * b[2];
    double c2 = a[0] * b[1] - a[1] * b[0];
    c[0] = c0; c[1] = c1; c[2] = c2;
}

static double dot(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void mat_mul(const double A[3][3], const double B[3][3], double C[3][3]) {
    double t[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t[i][j] = A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j];
    memcpy(C, t, sizeof t);
}

static void rpy_matrix(double roll, double pitch, double yaw, double Rm[3][3]) {
    /* R = Rz(yaw) Ry(pitch) Rx(roll): fixed axes X, then Y, then Z */
    double cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch);
    double cy = cos(yaw), sy = sin(yaw);
    Rm[0][0] = cy * cp; Rm[0][1] = cy * sp * sr - sy * cr; Rm[0][2] = cy * sp * cr + sy * sr;
    Rm[1][0] = sy * cp; Rm[1][1] = sy * sp * sr + cy * cr; Rm[1][2] = sy * sp * cr - cy * sr;
    Rm[2][0] = -sp;     Rm[2][1] = cp * sr;                Rm[2][2] = cp * cr;
}

/* solve A x = b for a small dense system by Gaussian elimination with partial
 * pivoting; returns 0 if singular */
static int solve_dense(int n, double *A, double *b) {
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(A[r * n + c]) > fabs(A[p * n + c])) p = r;
        if (fabs(A[p * n + c]) < 1e-300) return 0;
        if (p != c) {
            for (int k = 0; k < n; k++) {
                double t = A[c * n + k]; A[c * n + k] = A[p * n + k]; A[p * n + k] = t;
            }
            double t = b[c]; b[c] = b[p]; b[p] = t;
        }
        for (int r = c + 1; r < n; r++) {
            double f = A[r * n + c] / A[c * n + c];
            if (f == 0.0) continue;
            for (int k = c; k < n; k++) A[r * n + k] -= f * A[c * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int c = n - 1; c >= 0; c--) {
        double s = b[c];
        for (int k = c + 1; k < n; k++) s -= A[c * n + k] * b[k];
        b[c] = s / A[c * n + c];
    }
    return 1;
}

/* ---------- kinematics and rigid-body dynamics ---------- */

typedef struct {
    double Rp[NJ][3][3];   /* rotation parent <- child, at the current q */
    double p[NJ][3];       /* child origin in the parent frame */
    double Rb[NJ][3][3];   /* rotation base <- body k */
    double ob[NJ][3];      /* body origin in base */
} Kin;

static void kinematics(const ModelData *m, const double q[3], Kin *k) {
    for (int j = 0; j < NJ; j++) {
        double c = cos(q[j]), s = sin(q[j]);
        /* Rp = R0 Rz(q): only the first two columns change */
        const double (*A)[3] = m->R0[j];
        for (int i = 0; i < 3; i++) {
            k->Rp[j][i][0] = A[i][0] * c + A[i][1] * s;
            k->Rp[j][i][1] = -A[i][0] * s + A[i][1] * c;
            k->Rp[j][i][2] = A[i][2];
        }
        memcpy(k->p[j], m->p0[j], sizeof k->p[j]);
        if (j == 0) {               /* the base frame is the identity */
            memcpy(k->Rb[0], k->Rp[0], sizeof k->Rb[0]);
            memcpy(k->ob[0], m->p0[0], sizeof k->ob[0]);
            continue;
        }
        double d[3];
        mat_vec(k->Rb[j - 1], m->p0[j], d);
        for (int i = 0; i < 3; i++) k->ob[j][i] = k->ob[j - 1][i] + d[i];
        mat_mul(k->Rb[j - 1], k->Rp[j], k->Rb[j]);
    }
}

static void link_inertia(const ModelData *m, int j, double I[3][3]) {
    const double *L = &m->r[VR_link_inertia_1_1 + 6 * j];
    I[0][0] = L[0]; I[1][1] = L[1]; I[2][2] = L[2];
    I[0][1] = I[1][0] = L[3];
    I[0][2] = I[2][0] = L[4];
    I[1][2] = I[2][1] = L[5];
}

/* recursive Newton-Euler: joint torques for (qd, qdd) with gravity vector grav */
static void rnea(const ModelData *m, const Kin *k, const double qd[3], const double qdd[3],
                 const double grav[3], double tau[3]) {
    double w[NJ][3], dw[NJ][3], a[NJ][3], F[NJ][3], N[NJ][3];
    double wp[3], dwp[3];
    double ap[3] = {-grav[0], -grav[1], -grav[2]};
    for (int j = 0; j < NJ; j++) {
        const double *c = &m->r[VR_link_com_1_1 + 3 * j];
        double mass = m->r[VR_link_mass_1 + j];
        double t1[3], t2[3], wpj[3] = {0, 0, 0}, dwpj[3] = {0, 0, 0};
        /* origin acceleration in the parent frame, then into body j (the
         * base does not move: body 1's parent terms vanish) */
        if (j == 0) {
            mat_t_vec(k->Rp[j], ap, a[j]);
        } else {
            cross(dwp, k->p[j], t1);
            cross(wp, k->p[j], t2);
            cross(wp, t2, t2);
            double ao[3] = {ap[0] + t1[0] + t2[0], ap[1] + t1[1] + t2[1], ap[2] + t1[2] + t2[2]};
            mat_t_vec(k->Rp[j], ao, a[j]);
            mat_t_vec(k->Rp[j], wp, wpj);
            mat_t_vec(k->Rp[j], dwp, dwpj);
        }
        w[j][0] = wpj[0]; w[j][1] = wpj[1]; w[j][2] = wpj[2] + qd[j];
        /* dw = R^T dw_p + qdd z + (R^T w_p) x (qd z) */
        dw[j][0] = dwpj[0] + wpj[1] * qd[j];
        dw[j][1] = dwpj[1] - wpj[0] * qd[j];
        dw[j][2] = dwpj[2] + qdd[j];
        /* mass-centre acceleration */
        double ac[3];
        cross(dw[j], c, t1);
        cross(w[j], c, t2);
        cross(w[j], t2, t2);
        for (int i = 0; i < 3; i++) ac[i] = a[j][i] + t1[i] + t2[i];
        for (int i = 0; i < 3; i++) F[j][i] = mass * ac[i];
        double I[3][3], Iw[3], Idw[3];
        link_inertia(m, j, I);
        mat_vec(I, w[j], Iw);
        mat_vec(I, dw[j], Idw);
        cross(w[j], Iw, t1);
        for (int i = 0; i < 3; i++) N[j][i] = Idw[i] + t1[i];
        memcpy(wp, w[j], sizeof wp);
        memcpy(dwp, dw[j], sizeof dwp);
        memcpy(ap, a[j], sizeof ap);
    }
    double f[3] = {0, 0, 0}, n[3] = {0, 0, 0};
    for (int j = NJ - 1; j >= 0; j--) {
        const double *c = &m->r[VR_link_com_1_1 + 3 * j];
        double fc[3] = {0, 0, 0}, nc[3] = {0, 0, 0}, t[3];
        if (j + 1 < NJ) {
            mat_vec(k->Rp[j + 1], f, fc);
            mat_vec(k->Rp[j + 1], n, nc);
        }
        double fj[3], nj[3];
        for (int i = 0; i < 3; i++) fj[i] = F[j][i] + fc[i];
        cross(c, F[j], t);
        for (int i = 0; i < 3; i++) nj[i] = N[j][i] + nc[i] + t[i];
        if (j + 1 < NJ) {
            cross(k->p[j + 1], fc, t);
            for (int i = 0; i < 3; i++) nj[i] += t[i];
        }
        tau[j] = nj[2];
        memcpy(f, fj, sizeof f);
        memcpy(n, nj, sizeof n);
    }
}

static void gravity_vec(const ModelData *m, double g[3]) {
    g[0] = R(gravity_1); g[1] = R(gravity_2); g[2] = R(gravity_3);
}

/* joint-space mass matrix from the links' Jacobians in the base frame:
 * M = sum_k m_k Jv_k^T Jv_k + Jw_k^T (R_k I_k R_k^T) Jw_k
 * (cheaper than one RNEA per column; checked against pinocchio's CRBA).
 * The rotational part is taken in the link's own frame: with u_a = R_k^T z_a,
 * z_a^T R_k I_k R_k^T z_b = u_a^T I_k u_b. */
static void mass_matrix(const ModelData *m, const Kin *k, double M[3][3]) {
    double z[NJ][3];
    for (int j = 0; j < NJ; j++)
        for (int i = 0; i < 3; i++) z[j][i] = k->Rb[j][i][2];
    memset(M, 0, 9 * sizeof(double));
    for (int l = 0; l < NJ; l++) {
        double pc[3], Jv[NJ][3], I[3][3], u[NJ][3], Iu[NJ][3];
        mat_vec(k->Rb[l], &m->r[VR_link_com_1_1 + 3 * l], pc);
        for (int i = 0; i < 3; i++) pc[i] += k->ob[l][i];
        link_inertia(m, l, I);
        for (int j = 0; j <= l; j++) {
            double r[3] = {pc[0] - k->ob[j][0], pc[1] - k->ob[j][1], pc[2] - k->ob[j][2]};
            cross(z[j], r, Jv[j]);
            mat_t_vec(k->Rb[l], z[j], u[j]);
            mat_vec(I, u[j], Iu[j]);
        }
        double mass = m->r[VR_link_mass_1 + l];
        for (int a = 0; a <= l; a++)
            for (int b = a; b <= l; b++) {
                double v = mass * dot(Jv[a], Jv[b]) + dot(u[b], Iu[a]);
                M[a][b] += v;
                if (b != a) M[b][a] += v;
            }
    }
}

/* joint-space mass matrix M (3x3) and bias h = C(q,qd) qd + g(q) */
static void joint_space(const ModelData *m, const Kin *k, const double qd[3],
                        double M[3][3], double h[3]) {
    const double zero[3] = {0, 0, 0};
    double g[3];
    gravity_vec(m, g);
    rnea(m, k, qd, zero, g, h);
    mass_matrix(m, k, M);
}

static void tip_point(const ModelData *m, const Kin *k, double tip[3]) {
    double d[3];
    mat_vec(k->Rb[NJ - 1], &m->r[VR_tool_xyz_1], d);
    for (int i = 0; i < 3; i++) tip[i] = k->ob[NJ - 1][i] + d[i];
}

/* contact of the tool (through its optional pad) with the horizontal
 * surface: spring-dampers that push, never pull */
static void contact_force(const ModelData *m, const double tip[3], const double v[3],
                          double F[3]) {
    F[0] = F[1] = F[2] = 0.0;
    if (!m->b[VRB_surface_enabled]) return;
    double above = tip[2] - R(surface_height);   /* tool point above the surface */
    double fz = 0.0;
    double pad = R(pad_thickness);
    if (pad > 0.0 && above < pad) {
        double c = pad - (above > 0.0 ? above : 0.0);  /* pad compression, at most pad */
        fz += R(pad_stiffness) * c - R(pad_damping) * v[2];
    }
    if (above < 0.0) fz += -R(surface_stiffness) * above - R(surface_damping) * v[2];
    F[2] = fz > 0.0 ? fz : 0.0;
}

/* total force on the tool point (base frame) and tau_ext = J_tip^T F */
static void tool_forces(const ModelData *m, const Kin *k, const double qd[3], double tau[3],
                        double F[3], double Fc[3], double *power) {
    double mh = m->hanging_attached ? R(hanging_mass) : 0.0;
    if (!m->b[VRB_surface_enabled] && mh == 0.0 && R(force_ext_1) == 0.0
        && R(force_ext_2) == 0.0 && R(force_ext_3) == 0.0) {
        /* nothing acts on the tool point: no torque, no power */
        for (int i = 0; i < 3; i++) tau[i] = F[i] = Fc[i] = 0.0;
        *power = 0.0;
        return;
    }
    double tip[3], Jc[NJ][3], v[3] = {0, 0, 0};
    tip_point(m, k, tip);
    for (int j = 0; j < NJ; j++) {
        double z[3] = {k->Rb[j][0][2], k->Rb[j][1][2], k->Rb[j][2][2]};
        double r[3] = {tip[0] - k->ob[j][0], tip[1] - k->ob[j][1], tip[2] - k->ob[j][2]};
        cross(z, r, Jc[j]);
        for (int i = 0; i < 3; i++) v[i] += Jc[j][i] * qd[j];
    }
    contact_force(m, tip, v, Fc);
    double g[3];
    gravity_vec(m, g);
    F[0] = R(force_ext_1) + Fc[0] + mh * g[0];
    F[1] = R(force_ext_2) + Fc[1] + mh * g[1];
    F[2] = R(force_ext_3) + Fc[2] + mh * g[2];
    for (int j = 0; j < NJ; j++) tau[j] = dot(Jc[j], F);
    *power = dot(F, v);
}

static double potential_energy(const ModelData *m, const Kin *k) {
    double g[3], V = 0.0;
    gravity_vec(m, g);
    for (int j = 0; j < NJ; j++) {
        double pc[3];
        mat_vec(k->Rb[j], &m->r[VR_link_com_1_1 + 3 * j], pc);
        for (int i = 0; i < 3; i++) pc[i] += k->ob[j][i];
        V -= m->r[VR_link_mass_1 + j] * dot(g, pc);
    }
    return V;
}

/* ---------- drives ---------- */

static int powered(const ModelData *m) { return m->b[VRB_servo_enable] != 0; }

static void friction_params(const ModelData *m, int j, double *mu, double *kf, double *kf2) {
    if (m->b[VRB_improved_friction]) {
        *mu = m->r[VR_improved_tau_mu_1 + j];
        *kf = m->r[VR_improved_K_f_1 + j];
        *kf2 = m->r[VR_improved_K_f2_1 + j];
    } else {
        *mu = m->r[VR_tau_mu_1 + j];
        *kf = m->r[VR_K_f_1 + j];
        *kf2 = m->r[VR_K_f2_1 + j];
    }
}

/* current command of the velocity servo and the saturated armature current */
static double armature_current(ModelData *m, int j, double omega) {
    if (!powered(m)) { m->i_cmd[j] = 0.0; return 0.0; }
    double vmax = R(v_in_max);
    double v = m->r[VR_servo_voltage_1 + j];
    if (v > vmax) v = vmax;
    if (v < -vmax) v = -vmax;
    double ic = R(K_SF) * R(amp_K_P) * (v - R(K_tach) * omega);
    m->i_cmd[j] = ic;
    double imax = R(i_max);
    return ic > imax ? imax : (ic < -imax ? -imax : ic);
}

/* sliding friction torque with direction s (+1/-1) */
static double sliding_friction(const ModelData *m, int j, double omega, int s) {
    double mu, kf, kf2;
    friction_params(m, j, &mu, &kf, &kf2);
    return mu * s + kf * omega + kf2 * omega * omega * s;
}

/* ---------- constrained motor-side dynamics ---------- */

typedef struct {
    double F[3];         /* total force on the tool point */
    double Fc[3];        /* contact part of it */
    double p_ext;        /* power of F */
    double Mm[3][3];     /* J_a + T^T M T */
    double tau[3];       /* K_m i - friction(sliding) - T^T (h - tau_ext) */
    double i[3];
    double fric[3];      /* sliding friction torques (0 for stuck motors) */
    double qd[3];
    Kin kin;
    double M[3][3];
} Dyn;

static void motor_side(ModelData *m, const double *theta, const double *omega, Dyn *d) {
    double q[3], hq[3], te[3], load[3];
    mat_vec(m->T, theta, q);
    mat_vec(m->T, omega, d->qd);
    kinematics(m, q, &d->kin);
    joint_space(m, &d->kin, d->qd, d->M, hq);
    tool_forces(m, &d->kin, d->qd, te, d->F, d->Fc, &d->p_ext);
    for (int i = 0; i < 3; i++) hq[i] -= te[i];
    mat_t_vec(m->T, hq, load);
    double MT[3][3];
    mat_mul(d->M, m->T, MT);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            d->Mm[r][c] = m->T[0][r] * MT[0][c] + m->T[1][r] * MT[1][c] + m->T[2][r] * MT[2][c];
    for (int j = 0; j < 3; j++) {
        d->Mm[j][j] += m->r[VR_J_a_1 + j];
        d->i[j] = armature_current(m, j, omega[j]);
        d->fric[j] = m->mode[j] == MODE_STUCK ? 0.0
                     : sliding_friction(m, j, omega[j], m->slide_dir[j]);
        d->tau[j] = m->r[VR_K_m_1 + j] * d->i[j] - d->fric[j] - load[j];
    }
}

/* constraint rows: braked joints (rows of T), then stuck motors (unit rows);
 * rows dependent on earlier ones are dropped. owner[r] = motor index for stuck
 * rows, -1 for brake rows. */
static int constraint_rows(const ModelData *m, double A[6][3], int owner[6]) {
    double basis[3][3];
    int nb = 0, n = 0;
    for (int pass = 0; pass < 2; pass++) {
        for (int j = 0; j < NJ; j++) {
            double row[3];
            if (pass == 0) {
                if (!(m->brake && m->b[VRB_braked_joint_1 + j])) continue;
                row[0] = m->T[j][0]; row[1] = m->T[j][1]; row[2] = m->T[j][2];
            } else {
                if (m->mode[j] != MODE_STUCK) continue;
                row[0] = row[1] = row[2] = 0.0; row[j] = 1.0;
            }
            double res[3] = {row[0], row[1], row[2]};
            for (int b = 0; b < nb; b++) {
                double p = dot(res, basis[b]);
                for (int i = 0; i < 3; i++) res[i] -= p * basis[b][i];
            }
            double nr = sqrt(dot(res, res)), n0 = sqrt(dot(row, row));
            if (nr <= 1e-9 * n0 || nb == 3) continue;
            for (int i = 0; i < 3; i++) basis[nb][i] = res[i] / nr;
            nb++;
            memcpy(A[n], row, sizeof row);
            owner[n] = pass == 0 ? -1 : j;
            n++;
        }
    }
    return n;
}

/* the same system when the only constraints are stuck motors (no brake
 * holding): a stuck motor's acceleration is 0, the free motors solve their
 * block of Mm (symmetric positive definite: no pivoting needed), and a
 * stuck motor's lambda is what its row of Mm a leaves of its torque */
static void stuck_motor_accel(ModelData *m, const Dyn *d, double acc[3]) {
    int f[NJ], nf = 0;
    for (int j = 0; j < NJ; j++) {
        acc[j] = 0.0;
        m->lambda[j] = 0.0;
        if (m->mode[j] != MODE_STUCK) f[nf++] = j;
    }
    double K[NJ][NJ], b[NJ];
    for (int r = 0; r < nf; r++) {
        for (int c = 0; c < nf; c++) K[r][c] = d->Mm[f[r]][f[c]];
        b[r] = d->tau[f[r]];
    }
    for (int c = 0; c < nf; c++)
        for (int r = c + 1; r < nf; r++) {
            double g = K[r][c] / K[c][c];
            for (int k = c + 1; k < nf; k++) K[r][k] -= g * K[c][k];
            b[r] -= g * b[c];
        }
    for (int c = nf - 1; c >= 0; c--) {
        double s = b[c];
        for (int k = c + 1; k < nf; k++) s -= K[c][k] * b[k];
        b[c] = s / K[c][c];
        acc[f[c]] = b[c];
    }
    for (int j = 0; j < NJ; j++)
        if (m->mode[j] == MODE_STUCK)
            m->lambda[j] = d->tau[j] - (d->Mm[j][0] * acc[0] + d->Mm[j][1] * acc[1]
                                        + d->Mm[j][2] * acc[2]);
}

static int brake_rows(const ModelData *m) {
    if (!m->brake) return 0;
    for (int j = 0; j < NJ; j++) if (m->b[VRB_braked_joint_1 + j]) return 1;
    return 0;
}

/* solve Mm a = tau - A^T lam, A a = 0; writes lambda of stuck motors to m */
static void constrained_accel(ModelData *m, const Dyn *d, double acc[3]) {
    if (!brake_rows(m)) { stuck_motor_accel(m, d, acc); return; }
    double A[6][3];
    int owner[6];
    int nc = constraint_rows(m, A, owner);
    double K[81], rhs[9];
    int n = 3 + nc;
    memset(K, 0, sizeof K);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) K[r * n + c] = d->Mm[r][c];
        rhs[r] = d->tau[r];
    }
    for (int c = 0; c < nc; c++) {
        for (int i = 0; i < 3; i++) {
            K[i * n + 3 + c] = A[c][i];
            K[(3 + c) * n + i] = A[c][i];
        }
        rhs[3 + c] = 0.0;
    }
    for (int j = 0; j < NJ; j++) m->lambda[j] = 0.0;
    if (!solve_dense(n, K, rhs)) { acc[0] = acc[1] = acc[2] = 0.0; return; }
    for (int i = 0; i < 3; i++) acc[i] = rhs[i];
    for (int c = 0; c < nc; c++)
        if (owner[c] >= 0) m->lambda[owner[c]] = rhs[3 + c];
}

/* state layout: theta[3], omega[3], energy[3], dissipated, net, quiescent */
static void derivatives_from(ModelData *m, const double *x, const Dyn *d, const double *acc,
                             double *dx) {
    double diss = 0.0, net = 0.0;
    for (int j = 0; j < NJ; j++) {
        double w = x[3 + j], i = d->i[j];
        double Rt = m->r[VR_R_a_1 + j] + m->r[VR_R_Tr_1 + j];
        double p = (Rt * i + m->r[VR_K_m_1 + j] * w) * i;
        dx[j] = w;
        dx[3 + j] = acc[j];
        dx[6 + j] = p > 0.0 ? p : 0.0;
        diss += i * i * Rt + d->fric[j] * w;
        net += p;
    }
    dx[9] = diss;
    dx[10] = net;
    dx[11] = powered(m) ? 3.0 * R(V_cc) * R(I_quiescent) : 0.0;
    dx[12] = d->p_ext;
}

static void derivatives_at(ModelData *m, const double *x, double *dx) {
    Dyn d;
    motor_side(m, x, x + 3, &d);
    double acc[3];
    constrained_accel(m, &d, acc);
    derivatives_from(m, x, &d, acc, dx);
}

void model_get_states(const ModelData *m, double *x) {
    for (int s = 0; s < N_STATES; s++) x[s] = m->r[STATE_VR[s]];
}

void model_set_states(ModelData *m, const double *x) {
    for (int s = 0; s < N_STATES; s++) m->r[STATE_VR[s]] = x[s];
    m->outputs_valid = 0;
    m->k1_valid = 0;
}

void model_derivatives(ModelData *m, double *dx) {
    double x[N_STATES];
    model_get_states(m, x);
    derivatives_at(m, x, dx);
}

/* ---------- discrete decisions: brakes, stiction ---------- */

/* inelastic stop of braked joints: project omega so braked joint speeds are 0 */
static void apply_brake_impulse(ModelData *m) {
    double *omega = &m->r[VR_motor_speed_1];
    int saved[NJ];
    for (int j = 0; j < NJ; j++) { saved[j] = m->mode[j]; m->mode[j] = MODE_SLIDING; }
    double A[6][3];
    int owner[6];
    int nc = constraint_rows(m, A, owner);
    for (int j = 0; j < NJ; j++) m->mode[j] = saved[j];
    if (nc == 0) return;
    Dyn d;
    motor_side(m, &m->r[VR_motor_angle_1], omega, &d);
    /* K [dw; P] = [0; -A w] */
    int n = 3 + nc;
    double K[81], rhs[9];
    memset(K, 0, sizeof K);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) K[r * n + c] = d.Mm[r][c];
        rhs[r] = 0.0;
    }
    for (int c = 0; c < nc; c++) {
        for (int i = 0; i < 3; i++) { K[i * n + 3 + c] = A[c][i]; K[(3 + c) * n + i] = A[c][i]; }
        rhs[3 + c] = -dot(A[c], omega);
    }
    if (!solve_dense(n, K, rhs)) return;
    for (int j = 0; j < NJ; j++) omega[j] += rhs[j];
    for (int c = 0; c < nc; c++) {       /* exact zeros for pure motor rows */
        int nz = 0, idx = -1;
        for (int i = 0; i < 3; i++) if (A[c][i] != 0.0) { nz++; idx = i; }
        if (nz == 1) omega[idx] = 0.0;
    }
}

/* decide stuck/sliding for motors at rest: stuck while the static friction
 * needed stays within tau_mu, else slide in the direction of the push */
static void decide_stiction(ModelData *m, const int candidate[NJ]) {
    double *omega = &m->r[VR_motor_speed_1];
    for (int j = 0; j < NJ; j++)
        if (candidate[j]) { m->mode[j] = MODE_STUCK; omega[j] = 0.0; }
    for (int iter = 0; iter < NJ + 1; iter++) {
        Dyn d;
        motor_side(m, &m->r[VR_motor_angle_1], omega, &d);
        double acc[3];
        constrained_accel(m, &d, acc);
        int worst = -1;
        double excess = 0.0;
        for (int j = 0; j < NJ; j++) {
            if (m->mode[j] != MODE_STUCK) continue;
            double mu, kf, kf2;
            friction_params(m, j, &mu, &kf, &kf2);
            double e = fabs(m->lambda[j]) - mu;
            if (e > excess) { excess = e; worst = j; }
        }
        if (worst < 0) {
            /* these are the derivatives at this state with these modes: keep
             * them as the next RK4 step's first stage */
            double x[N_STATES];
            model_get_states(m, x);
            derivatives_from(m, x, &d, acc, m->k1);
            memcpy(m->k1_icmd, m->i_cmd, sizeof m->k1_icmd);
            m->k1_valid = 1;
            return;
        }
        m->mode[worst] = MODE_SLIDING;
        m->slide_dir[worst] = m->lambda[worst] > 0.0 ? 1 : -1;
    }
}

static void refresh_brake(ModelData *m) {
    int want = !powered(m);
    int any = 0;
    for (int j = 0; j < NJ; j++) any |= m->b[VRB_braked_joint_1 + j];
    if (want && any && !m->brake) { m->brake = 1; apply_brake_impulse(m); }
    else m->brake = want && any;
    m->b[VRB_brake_engaged] = m->brake;
}

int model_update_discrete(ModelData *m) {
    double before[N_STATES], after[N_STATES];
    model_get_states(m, before);
    if (m->hanging_attached && m->time >= R(hanging_release_time)) m->hanging_attached = 0;
    refresh_brake(m);
    double *omega = &m->r[VR_motor_speed_1];
    int cand[NJ];
    for (int j = 0; j < NJ; j++) {
        cand[j] = m->mode[j] == MODE_STUCK
                  || fabs(omega[j]) < R(stiction_band)
                  || omega[j] * m->slide_dir[j] <= 0.0;
    }
    decide_stiction(m, cand);
    model_completed_step(m);
    model_get_states(m, after);
    m->outputs_valid = 0;
    return memcmp(before, after, sizeof before) != 0;
}

/* the largest |armature current| met: the command, saturated at i_max */
static void note_current_peak(ModelData *m, int j, double i_cmd_abs) {
    double a = i_cmd_abs > R(i_max) ? R(i_max) : i_cmd_abs;
    if (a > m->r[VR_current_peak_1 + j]) m->r[VR_current_peak_1 + j] = a;
}

void model_completed_step(ModelData *m) {
    for (int j = 0; j < NJ; j++) note_current_peak(m, j, fabs(m->i_cmd[j]));
    for (int j = 0; j < NJ; j++)
        if (fabs(m->i_cmd[j]) >= R(i_max)) m->overcurrent = 1;
    m->b[VRB_overcurrent] = m->overcurrent;
}

/* event indicators: per motor, sliding: omega * dir (stops at 0);
 * stuck: tau_mu - |lambda| (breaks away at 0); then i_max - |i_cmd| */
void model_event_indicators(ModelData *m, double *z) {
    double dx[N_STATES];
    model_derivatives(m, dx);   /* refreshes lambda and i_cmd */
    const double *omega = &m->r[VR_motor_speed_1];
    double A[6][3];
    int owner[6], held[NJ] = {0, 0, 0};
    int saved[NJ];
    for (int j = 0; j < NJ; j++) { saved[j] = m->mode[j]; m->mode[j] = MODE_SLIDING; }
    int nc = constraint_rows(m, A, owner);
    for (int j = 0; j < NJ; j++) m->mode[j] = saved[j];
    /* a motor whose unit row lies in the span of brake rows is held by the brake */
    for (int j = 0; j < NJ; j++) {
        if (!m->brake || nc == 0) continue;
        double row[3] = {0, 0, 0};
        row[j] = 1.0;
        double G[9], b[3];
        for (int r = 0; r < nc; r++) {
            for (int c = 0; c < nc; c++) G[r * nc + c] = dot(A[r], A[c]);
            b[r] = dot(A[r], row);
        }
        if (!solve_dense(nc, G, b)) continue;
        double res[3] = {row[0], row[1], row[2]};
        for (int r = 0; r < nc; r++)
            for (int i = 0; i < 3; i++) res[i] -= b[r] * A[r][i];
        held[j] = sqrt(dot(res, res)) < 1e-9;
    }
    for (int j = 0; j < NJ; j++) {
        double mu, kf, kf2;
        friction_params(m, j, &mu, &kf, &kf2);
        if (held[j]) z[j] = 1.0;
        else if (m->mode[j] == MODE_STUCK) z[j] = mu - fabs(m->lambda[j]);
        else z[j] = omega[j] * m->slide_dir[j] + 1e-10;
        z[3 + j] = R(i_max) - fabs(m->i_cmd[j]);
    }
    /* contact onsets: the pad's face and the tool point meet the surface */
    z[6] = z[7] = 1.0;
    if (m->b[VRB_surface_enabled]) {
        double q[3], tip[3];
        Kin k;
        mat_vec(m->T, &m->r[VR_motor_angle_1], q);
        kinematics(m, q, &k);
        tip_point(m, &k, tip);
        double above = tip[2] - R(surface_height);
        if (R(pad_thickness) > 0.0) z[6] = above - R(pad_thickness);
        z[7] = above;
    }
}

/* ---------- co-simulation: fixed-step RK4 with mode handling ---------- */

static void rk4_step(ModelData *m, double h) {
    double x[N_STATES], k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], y[N_STATES];
    double imax_seen[NJ] = {0, 0, 0};
    model_get_states(m, x);
    if (m->k1_valid) {
        memcpy(k1, m->k1, sizeof k1);
        memcpy(m->i_cmd, m->k1_icmd, sizeof m->k1_icmd);
    } else {
        derivatives_at(m, x, k1);
    }
    m->k1_valid = 0;
    for (int j = 0; j < NJ; j++) if (fabs(m->i_cmd[j]) > imax_seen[j]) imax_seen[j] = fabs(m->i_cmd[j]);
    for (int s = 0; s < N_STATES; s++) y[s] = x[s] + 0.5 * h * k1[s];
    derivatives_at(m, y, k2);
    for (int s = 0; s < N_STATES; s++) y[s] = x[s] + 0.5 * h * k2[s];
    derivatives_at(m, y, k3);
    for (int s = 0; s < N_STATES; s++) y[s] = x[s] + h * k3[s];
    derivatives_at(m, y, k4);
    for (int s = 0; s < N_STATES; s++)
        x[s] += h / 6.0 * (k1[s] + 2.0 * k2[s] + 2.0 * k3[s] + k4[s]);
    for (int j = 0; j < NJ; j++) {
        note_current_peak(m, j, imax_seen[j]);
        if (imax_seen[j] >= R(i_max)) m->overcurrent = 1;
    }
    model_set_states(m, x);
    /* sliding motors that reached or passed rest: stop, then decide stiction */
    double *omega = &m->r[VR_motor_speed_1];
    int cand[NJ], any = 0;
    for (int j = 0; j < NJ; j++) {
        cand[j] = m->mode[j] == MODE_STUCK
                  || omega[j] * m->slide_dir[j] <= 0.0
                  || fabs(omega[j]) < R(stiction_band);
        any |= cand[j];
    }
    if (any) decide_stiction(m, cand);
    /* sliding motors keep the direction they move in */
    for (int j = 0; j < NJ; j++)
        if (m->mode[j] == MODE_SLIDING && omega[j] != 0.0) {
            int dir = omega[j] > 0 ? 1 : -1;
            if (dir != m->slide_dir[j]) { m->slide_dir[j] = dir; m->k1_valid = 0; }
        }
    m->b[VRB_overcurrent] = m->overcurrent;
}

void model_do_step(ModelData *m, double H) {
    double h = R(step_size);
    double t_end = m->time + H;
    int was = m->brake;
    m->k1_valid = 0;                /* inputs may have changed since the last step */
    refresh_brake(m);
    if (was != m->brake) {          /* brakes let go or caught: re-decide stiction now */
        int cand[NJ];
        for (int j = 0; j < NJ; j++) cand[j] = m->mode[j] == MODE_STUCK;
        decide_stiction(m, cand);
    }
    double t0 = m->time;
    double t_rel = R(hanging_release_time);
    long n = (long)floor(H / h + 1e-9);
    for (long s = 0; s <= n; s++) {
        double ts = t0 + s * h;                  /* start of this internal step */
        double dt = s < n ? h : H - n * h;
        if (dt <= 1e-12 * h) break;
        /* the hanging mass lets go exactly at its release time */
        if (m->hanging_attached && t_rel < ts + dt - 1e-12) {
            double part = t_rel - ts;
            if (part > 1e-12) { m->time = ts; rk4_step(m, part); }
            m->hanging_attached = 0;
            m->k1_valid = 0;
            if (dt - part > 1e-12) rk4_step(m, dt - (part > 1e-12 ? part : 0.0));
            continue;
        }
        rk4_step(m, dt);
    }
    m->time = t_end;
    m->outputs_valid = 0;
}

int model_next_event_time(const ModelData *m, double *t) {
    if (m->hanging_attached) { *t = R(hanging_release_time); return 1; }
    return 0;
}

/* ---------- setup, initial state, outputs ---------- */

void model_defaults(ModelData *m) {
    memset(m, 0, sizeof *m);
    for (int i = 0; i < N_REAL; i++) m->r[i] = REAL_START[i];
    for (int i = 0; i < N_BOOL; i++) m->b[i] = BOOL_START[i];
    for (int j = 0; j < NJ; j++) { m->slide_dir[j] = 1; m->mode[j] = MODE_STUCK; }
}

static int invert3(const double A[3][3], double B[3][3]) {
    double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
               - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
               + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    if (fabs(det) < 1e-300) return 0;
    B[0][0] = (A[1][1] * A[2][2] - A[1][2] * A[2][1]) / det;
    B[0][1] = (A[0][2] * A[2][1] - A[0][1] * A[2][2]) / det;
    B[0][2] = (A[0][1] * A[1][2] - A[0][2] * A[1][1]) / det;
    B[1][0] = (A[1][2] * A[2][0] - A[1][0] * A[2][2]) / det;
    B[1][1] = (A[0][0] * A[2][2] - A[0][2] * A[2][0]) / det;
    B[1][2] = (A[0][2] * A[1][0] - A[0][0] * A[1][2]) / det;
    B[2][0] = (A[1][0] * A[2][1] - A[1][1] * A[2][0]) / det;
    B[2][1] = (A[0][1] * A[2][0] - A[0][0] * A[2][1]) / det;
    B[2][2] = (A[0][0] * A[1][1] - A[0][1] * A[1][0]) / det;
    return 1;
}

int model_setup(ModelData *m, char *why, int why_len) {
    for (int j = 0; j < NJ; j++) {
        const double *rpy = &m->r[VR_joint_rpy_1_1 + 3 * j];
        rpy_matrix(rpy[0], rpy[1], rpy[2], m->R0[j]);
        memcpy(m->p0[j], &m->r[VR_joint_xyz_1_1 + 3 * j], sizeof m->p0[j]);
        for (int c = 0; c < NJ; c++) m->T[j][c] = m->r[VR_motor_to_joint_1_1 + 3 * j + c];
    }
    if (!invert3(m->T, m->Tinv)) {
        snprintf(why, why_len, "motor_to_joint is singular");
        return 1;
    }
    for (int j = 0; j < NJ; j++) {
        double I[3][3];
        link_inertia(m, j, I);
        /* positive semi-definite: leading minors (Sylvester, with tolerance) */
        double d1 = I[0][0], d2 = I[0][0] * I[1][1] - I[0][1] * I[1][0];
        double d3 = I[0][0] * (I[1][1] * I[2][2] - I[1][2] * I[2][1])
                  - I[0][1] * (I[1][0] * I[2][2] - I[1][2] * I[2][0])
                  + I[0][2] * (I[1][0] * I[2][1] - I[1][1] * I[2][0]);
        if (d1 < 0 || d2 < -1e-12 || d3 < -1e-12) {
            snprintf(why, why_len, "link_inertia[%d,*] is not positive semi-definite", j + 1);
            return 1;
        }
    }
    return 0;
}

void model_initialize(ModelData *m) {
    double q[3] = {R(q_start_1), R(q_start_2), R(q_start_3)};
    double qd[3] = {R(qd_start_1), R(qd_start_2), R(qd_start_3)};
    double th[3], w[3];
    mat_vec(m->Tinv, q, th);
    mat_vec(m->Tinv, qd, w);
    for (int j = 0; j < NJ; j++) {
        m->r[VR_motor_angle_1 + j] = th[j];
        m->r[VR_motor_speed_1 + j] = w[j];
        m->r[VR_energy_1 + j] = 0.0;
        m->r[VR_current_peak_1 + j] = 0.0;
        m->slide_dir[j] = w[j] < 0 ? -1 : 1;
        m->mode[j] = MODE_SLIDING;
    }
    R(energy_dissipated) = R(energy_net) = R(energy_quiescent) = R(energy_external) = 0.0;
    m->hanging_attached = R(hanging_mass) > 0.0 && R(hanging_release_time) > m->time;
    m->overcurrent = 0;
    m->brake = 0;
    int cand[NJ];
    refresh_brake(m);
    for (int j = 0; j < NJ; j++) cand[j] = fabs(m->r[VR_motor_speed_1 + j]) < R(stiction_band);
    decide_stiction(m, cand);
    m->b[VRB_overcurrent] = 0;
    m->outputs_valid = 0;
}

void model_update_outputs(ModelData *m) {
    if (m->outputs_valid) return;
    double x[N_STATES], dx[N_STATES];
    model_get_states(m, x);
    derivatives_at(m, x, dx);
    double q[3], qd[3];
    mat_vec(m->T, x, q);
    mat_vec(m->T, x + 3, qd);
    Kin k;
    kinematics(m, q, &k);
    double M[3][3], h[3];
    joint_space(m, &k, qd, M, h);
    double Mq[3];
    mat_vec(M, qd, Mq);
    double ke = 0.5 * dot(qd, Mq);
    for (int j = 0; j < NJ; j++) {
        double w = x[3 + j];
        ke += 0.5 * m->r[VR_J_a_1 + j] * w * w;
        double i = armature_current(m, j, w);
        m->r[VR_q_1 + j] = q[j];
        m->r[VR_qd_1 + j] = qd[j];
        m->r[VR_current_1 + j] = i;
        m->r[VR_motor_torque_1 + j] = m->r[VR_K_m_1 + j] * i;
        m->r[VR_der_motor_speed_1 + j] = dx[3 + j];
        m->r[VR_der_energy_1 + j] = dx[6 + j];
    }
    tip_point(m, &k, &m->r[VR_tip_position_1]);
    {
        double te[3], F[3], Fc[3], p;
        tool_forces(m, &k, qd, te, F, Fc, &p);
        for (int i = 0; i < 3; i++) {
            m->r[VR_tool_force_1 + i] = F[i];
            m->r[VR_contact_force_1 + i] = Fc[i];
        }
        R(der_energy_external) = p;
    }
    R(energy_total) = R(energy_1) + R(energy_2) + R(energy_3);
    R(kinetic_energy) = ke;
    R(potential_energy) = potential_energy(m, &k);
    R(der_energy_dissipated) = dx[9];
    R(der_energy_net) = dx[10];
    R(der_energy_quiescent) = dx[11];
    m->b[VRB_brake_engaged] = m->brake;
    m->b[VRB_overcurrent] = m->overcurrent;
    m->outputs_valid = 1;
}

V15_EXPORT int v15_rigid_body_terms(const double *params, const double *q, const double *qd,
                                    double *Mout, double *hout, double *gout) {
    static ModelData m;  /* large: keep off the stack */
    char why[128];
    memcpy(m.r, params, sizeof m.r);
    if (model_setup(&m, why, sizeof why)) return 1;
    Kin k;
    kinematics(&m, q, &k);
    double M[3][3], h[3], g[3], grav[3] = {m.r[VR_gravity_1], m.r[VR_gravity_2], m.r[VR_gravity_3]};
    const double zero[3] = {0, 0, 0};
    joint_space(&m, &k, qd, M, h);
    rnea(&m, &k, zero, zero, grav, g);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) Mout[3 * r + c] = M[r][c];
        hout[r] = h[r];
        gout[r] = g[r];
    }
    return 0;
}
