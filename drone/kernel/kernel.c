/* The flight loop in C: plant (motors, battery, ground effect, drag, Dryden gusts) + MuJoCo
   stepping + sensors + the flight software (a generated function) + the frame logged each cycle.

   This is a transcription of the Python reference loop (drone/flight.py with drone/model/plant.py,
   drone/model/motors.py, drone/model/battery.py, drone/model/aero.py,
   drone/model/thrust_table.py, drone/wind.py, drone/sensors.py and drone/frames.py, whose axis
   signs it takes from the Kernel struct): every expression keeps
   Python's operation order, so with the same inputs it computes the same doubles
   (tests/test_kernel.py checks whole flights bit for bit). Change both together.
   Compiled without -ffast-math and with -ffp-contract=off (no fused multiply-adds). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <string.h>
#include <time.h>
#include <mujoco/mujoco.h>
#include "kernel_layout.h"
#include "kernel_plant.h"  /* generated from drone/model/cycle.py (firmware_gen.pyc) */

/* MuJoCo's entry points, typed from its installed header (no re-typed signatures) */
typedef __typeof__(mj_step) *step_fn;
typedef __typeof__(mj_ray) *ray_fn;
_Static_assert(N_WARNING == mjNWARNING, "kernel_layout.h's N_WARNING is not mujoco.h's mjNWARNING");
typedef void (*fsw_fn)(const double *in, double *out, void *state);

/* --- battery and motors: drone.model.cycle's functions, generated (kernel_plant.h) ---------- */
static double battery_voltage(const Kernel *K)
{
    return py_battery_terminal(py_battery_ocv(K->soc, K->bat_soc, K->bat_shape, N_BAT, K->v_empty,
                                              K->v_full), K->current, K->r_ohm);
}

/* --- kinematics and truth (Plant._kinematics, Plant.truth, drone.frames) ---------------------- */
typedef struct { double rx, ry, rz, vx, vy, vz, wl0, wl1, wl2; } Kin;

static Kin kinematics(Kernel *K, const mjData *d)
{
    const double *qp = d->qpos + K->qadr, *qv = d->qvel + K->dadr;
    double w = qp[3], x = qp[4], y = qp[5], z = qp[6];
    double r00 = 1 - 2 * (y * y + z * z), r01 = 2 * (x * y - w * z), r02 = 2 * (x * z + w * y);
    double r10 = 2 * (x * y + w * z), r11 = 1 - 2 * (x * x + z * z), r12 = 2 * (y * z - w * x);
    double r20 = 2 * (x * z - w * y), r21 = 2 * (y * z + w * x), r22 = 1 - 2 * (x * x + y * y);
    double cx = K->com_body[0], cy = K->com_body[1], cz = K->com_body[2];
    Kin k;
    k.rx = r00 * cx + r01 * cy + r02 * cz;
    k.ry = r10 * cx + r11 * cy + r12 * cz;
    k.rz = r20 * cx + r21 * cy + r22 * cz;
    double sx = K->sub_off[0], sy = K->sub_off[1], sz = K->sub_off[2];
    K->r_sub[0] = r00 * sx + r01 * sy + r02 * sz;
    K->r_sub[1] = r10 * sx + r11 * sy + r12 * sz;
    K->r_sub[2] = r20 * sx + r21 * sy + r22 * sz;
    k.wl0 = qv[3]; k.wl1 = qv[4]; k.wl2 = qv[5];
    double ox = r00 * k.wl0 + r01 * k.wl1 + r02 * k.wl2;
    double oy = r10 * k.wl0 + r11 * k.wl1 + r12 * k.wl2;
    double oz = r20 * k.wl0 + r21 * k.wl1 + r22 * k.wl2;
    k.vx = qv[0] + oy * k.rz - oz * k.ry;
    k.vy = qv[1] + oz * k.rx - ox * k.rz;
    k.vz = qv[2] + ox * k.ry - oy * k.rx;
    K->alt_cog = qp[2] + k.rz;
    return k;
}

static double clamp1(double s) { return s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s); }

void kernel_truth(Kernel *K, const mjModel *m, const mjData *d)
{
    (void)m;
    Kin k = kinematics(K, d);
    const double *qp = d->qpos + K->qadr, *sd = d->sensordata;
    double *T = K->vals + V_TRUTH;
    double w = qp[3], x = qp[4], y = qp[5], z = qp[6];
    const double *S = K->frd_sign;  /* drone.frames.FRD_SIGNS: MuJoCo axes -> firmware axes */
    T[T_T_S] = d->time;
    T[T_X_M] = S[0] * (qp[0] + k.rx);
    T[T_Y_M] = S[1] * (qp[1] + k.ry);
    T[T_ALT_M] = -(S[2] * (qp[2] + k.rz));  /* altitude: up, the NED z negated */
    T[T_VX_M_S] = S[0] * k.vx; T[T_VY_M_S] = S[1] * k.vy; T[T_VZ_M_S] = S[2] * k.vz;
    {   /* quat_to_euler_frd on quat_to_frd(w, x, y, z) */
        double X = S[0] * x, Y = S[1] * y, Z = S[2] * z;
        T[T_ROLL_RAD] = atan2(2.0 * (w * X + Y * Z), 1.0 - 2.0 * (X * X + Y * Y));
        T[T_PITCH_RAD] = asin(clamp1(2.0 * (w * Y - Z * X)));
        T[T_YAW_RAD] = atan2(2.0 * (w * Z + X * Y), 1.0 - 2.0 * (Y * Y + Z * Z));
    }
    T[T_QW] = w; T[T_QX] = x; T[T_QY] = y; T[T_QZ] = z;
    T[T_P_RAD_S] = S[0] * k.wl0; T[T_Q_RAD_S] = S[1] * k.wl1; T[T_R_RAD_S] = S[2] * k.wl2;
    int a = K->acc_adr;
    T[T_FX_M_S2] = S[0] * sd[a]; T[T_FY_M_S2] = S[1] * sd[a + 1]; T[T_FZ_M_S2] = S[2] * sd[a + 2];
    double sonar = sd[K->sonar_adr];
    T[T_SONAR_RANGE_M] = sonar >= 0.0 ? sonar : INFINITY;
    T[T_BATTERY_V] = battery_voltage(K);
    T[T_BATTERY_SOC] = K->soc;
    for (int i = 0; i < 4; i++) T[T_W1 + i] = K->spin[i] * K->omega[i];
    T[T_TILT_RAD] = acos(clamp1(1.0 - 2.0 * (x * x + y * y)));
    T[T_WORLD_X_M] = qp[0] + k.rx; T[T_WORLD_Y_M] = qp[1] + k.ry; T[T_WORLD_Z_M] = qp[2] + k.rz;
}

/* --- sensors (Sensors.measure / Sensors.step) ----------------------------------------------- */
static void measure(Kernel *K, const double *n, double *out)
{
    const double *T = K->vals + V_TRUTH;
    double r = T[T_SONAR_RANGE_M], sonar, t = T[T_T_S];
    if (r < K->smin) sonar = K->junk + K->junk_std * n[7];
    else if (r > K->smax || !isfinite(r)) sonar = 0.0;
    else sonar = r + K->sonar_std * n[6];
    if (n[9] < K->drop) sonar = 0.0;
    if (0.0 <= K->stuck_s && K->stuck_s <= t && K->has_held) sonar = K->held;
    else { K->held = sonar; K->has_held = 1; }
    double pressure = K->p_dead ? 0.0 : K->p0 - K->grad * T[T_ALT_M] + K->p_std * n[8];
    double fvx = 0.0, fvy = 0.0, fvalid = 0.0;
    if (t + 1e-9 >= K->flow_next) {
        K->flow_next += K->flow_dt;
        double height = T[T_SONAR_RANGE_M] * cos(T[T_TILT_RAD]);
        if (K->flow_min <= height && height <= K->flow_max) {
            double cr = cos(T[T_ROLL_RAD]), sr = sin(T[T_ROLL_RAD]);
            double cp = cos(T[T_PITCH_RAD]), sp = sin(T[T_PITCH_RAD]);
            double cy = cos(T[T_YAW_RAD]), sy = sin(T[T_YAW_RAD]);
            double vx = T[T_VX_M_S], vy = T[T_VY_M_S], vz = T[T_VZ_M_S];
            double bx = cp * cy * vx + cp * sy * vy - sp * vz;
            double by = (sr * sp * cy - cr * sy) * vx + (sr * sp * sy + cr * cy) * vy + sr * cp * vz;
            fvx = bx + K->flow_std * n[10];
            fvy = by + K->flow_std * n[11];
            fvalid = 1.0;
        }
    }
    const double *b = K->bias, *s = K->std;
    out[0] = py_quant_sat(T[T_FX_M_S2] + b[0] + s[0] * n[0], K->alsb, K->ar);
    out[1] = py_quant_sat(T[T_FY_M_S2] + b[1] + s[1] * n[1], K->alsb, K->ar);
    out[2] = py_quant_sat(T[T_FZ_M_S2] + b[2] + s[2] * n[2], K->alsb, K->ar);
    out[3] = py_quant_sat(T[T_P_RAD_S] + b[3] + s[3] * n[3], K->glsb, K->gr);
    out[4] = py_quant_sat(T[T_Q_RAD_S] + b[4] + s[4] * n[4], K->glsb, K->gr);
    out[5] = py_quant_sat(T[T_R_RAD_S] + b[5] + s[5] * n[5], K->glsb, K->gr);
    out[6] = sonar; out[7] = pressure; out[8] = T[T_BATTERY_V];
    out[9] = 100.0 * T[T_BATTERY_SOC];
    out[10] = fvx; out[11] = fvy; out[12] = fvalid;
}

static const double IDEAL[NOISE_COLS] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0};
static const mjtByte NO_GROUND_GROUPS[6] = {1, 1, 0, 0, 0, 0};

/* --- plant: one control period (Plant.set_commands) ---------------------------------------- */
static void set_commands(Kernel *K, const mjModel *m, mjData *d, const double *cmd, int armed)
{
    double period = K->dt;
    Kin k = kinematics(K, d);
    double v = battery_voltage(K);
    double thrust[4], gains[4] = {1.0, 1.0, 1.0, 1.0};
    for (int i = 0; i < 4; i++) {
        double c = py_motor_clamp(cmd[i], armed, K->cmd_min, K->cmd_max);
        double w_ss = (c <= 0.0 || v <= 0.0) ? 0.0
            : py_rotor_speed(K->tab_cmd, K->tab_hz, K->n_table, c) * v / K->table_v;
        double dd = K->omega[i] - w_ss;
        thrust[i] = py_thrust_for_rotor_speed(K->tab_hz, K->tab_thrust, K->n_table,
                                              w_ss + dd * K->mot_m);
        K->omega[i] = w_ss + dd * K->mot_a;
    }
    K->current = py_battery_current(thrust, K->i_hover, K->i_elec, K->t_hover);
    K->soc = py_battery_soc_after(K->soc, K->current, period, K->cap_ah);
    if (K->ground_effect && K->alt_cog < K->ge_ceiling) {
        ray_fn ray = (ray_fn)K->mj_ray;
        mjtNum dir[3] = {0.0, 0.0, -1.0};
        for (int i = 0; i < 4; i++) {
            mjtNum pnt[3];
            int geom = -1;
            memcpy(pnt, d->site_xpos + 3 * K->rotor_site[i], sizeof pnt);
            double h = ray(m, d, pnt, dir, NO_GROUND_GROUPS, 1, -1, &geom, NULL);
            gains[i] = py_ray_gain(h, K->prop_radius, K->ge_max);
        }
    }
    double c = K->prop_izz / period;
    for (int i = 0; i < 4; i++) {
        d->ctrl[i] = thrust[i] * K->motor_gain[i] * gains[i];
        d->ctrl[4 + i] = c * (K->spin[i] * K->omega[i] - d->qvel[K->prop_dof[i]]);
    }
    if (K->drag) {
        double fx = -K->drag_xy * (k.vx - K->wind[0]);
        double fy = -K->drag_xy * (k.vy - K->wind[1]);
        double fz = -K->drag_z * (k.vz - K->wind[2]);
        double rx = K->r_sub[0], ry = K->r_sub[1], rz = K->r_sub[2];
        double *f = d->xfrc_applied + 6 * K->body;
        f[0] = fx; f[1] = fy; f[2] = fz;
        f[3] = ry * fz - rz * fy; f[4] = rz * fx - rx * fz; f[5] = rx * fy - ry * fx;
    }
}

/* --- Dryden gusts (DrydenWind.step): this period's gust, then the filters advance -------- */
static void dryden_step(Kernel *K, const double *n)
{
    const double *S = K->frd_sign;  /* the plant takes the air velocity in MuJoCo's axes */
    for (int i = 0; i < 3; i++) K->wind[i] = S[i] * K->dr_out[i];
    K->dr_xu = K->dr_ua * K->dr_xu + K->dr_ul * n[0];
    py_dryden_advance(K->dr_xv, K->dr_lat, n[1], n[2]);
    py_dryden_advance(K->dr_xw, K->dr_ver, n[3], n[4]);
    K->dr_out[0] = K->dr_uc * K->dr_xu;
    K->dr_out[1] = K->dr_lat[7] * K->dr_xv[0] + K->dr_lat[8] * K->dr_xv[1];
    K->dr_out[2] = K->dr_ver[7] * K->dr_xw[0] + K->dr_ver[8] * K->dr_xw[1];
}

/* Plant.state_finite: the sum of qpos and qvel is finite */
static int state_finite(const mjModel *m, const mjData *d)
{
    double s = 0.0;
    for (int i = 0; i < m->nq; i++) s += d->qpos[i];
    for (int i = 0; i < m->nv; i++) s += d->qvel[i];
    return isfinite(s);
}

/* Plant.health: 0 sound, else the stop reason */
static int health(Kernel *K, const mjModel *m, const mjData *d)
{
    if (!state_finite(m, d)) return STOP_NONFINITE;
    if (++K->health_calls >= K->warn_every) {
        K->health_calls = 0;
        for (int i = 0; i < N_WARNING; i++)
            if (d->warning[i].number > K->warn0[i]) return STOP_WARNING;
    }
    return STOP_DONE;
}

/* Run up to n control cycles from cycle k0. Per cycle j: setpoint row sp[j] (SETPOINT_COLS),
   gust_noise[j] (GUST_NOISE_COLS normals of the Dryden filters; unused in still air),
   noise[j] (NOISE_COLS; ignored without noise).
   Writes one frame row per cycle: t, then vals[row_map[i]] for the frame's n_row values (the
   layout drone.log.topics.FRAME declares; drone.kernel derives row_map from it). Stops early after a cycle that changed an event flag
   (calibrated, armed, landing, supervisor code) or found the simulation unsound; returns the
   stop reason and the number of cycles run in *done. */
int kernel_run(Kernel *K, mjModel *m, mjData *d, int k0, int n, const double *sp,
               const double *gust_noise, const double *noise, double *rows, int row_len,
               int *done)
{
    step_fn step = (step_fn)K->mj_step;
    fsw_fn fsw = (fsw_fn)K->fsw_step;
    double now[N_READ], src[N_READ + SETPOINT_COLS];
    int stop = STOP_DONE, j;
    for (j = 0; j < n && stop == STOP_DONE; j++) {
        double *row = rows + (size_t)j * row_len;
        double t = (double)(k0 + j) * K->dt;
        /* sensors, one sample late */
        measure(K, K->noise ? noise + (size_t)j * NOISE_COLS : IDEAL, now);
        const double *r = K->has_prev ? K->prev : now;
        memcpy(src, r, sizeof(double) * N_READ);
        memcpy(K->prev, now, sizeof now);
        K->has_prev = 1;
        /* the flight software */
        const double *s = sp + (size_t)j * SETPOINT_COLS;
        for (int i = 0; i < SETPOINT_COLS; i++) src[N_READ + i] = s[i];  /* no truth */
        for (int i = 0; i < K->n_in; i++) K->fsw_in[i] = src[K->in_map[i]];
        double *o = K->vals + V_OUT, *cmd = K->vals + V_CMD;
        fsw(K->fsw_in, o, K->fsw_state);
        for (int i = 0; i < 4; i++) cmd[i] = o[K->o_motor[i]];
        int armed = o[K->o_armed] > 0.5;
        if (K->dryden) dryden_step(K, gust_noise + (size_t)j * GUST_NOISE_COLS);
        set_commands(K, m, d, cmd, armed);
        /* the frame: what this cycle saw and did (time = the cycle's start) */
        memcpy(K->vals + V_READ, src, sizeof(double) * N_READ);
        row[0] = t;
        for (int i = 0; i < K->n_row; i++) row[1 + i] = K->vals[K->row_map[i]];
        /* physics (Plant.advance): sensors are read once per cycle, so MuJoCo evaluates them
           in the last step only (the state is the same either way); a non-finite state is
           never stepped (MuJoCo 4.1 can crash in collision on one): health() then stops */
        {
            int base = m->opt.disableflags;
            for (int i = 0; i < K->n_sub && state_finite(m, d); i++) {
                m->opt.disableflags = i < K->n_sub - 1 ? base | mjDSBL_SENSOR : base;
                step(m, d);
            }
            m->opt.disableflags = base;
        }
        kernel_truth(K, m, d);
        stop = health(K, m, d);
        {
            int f[4] = {o[K->o_cal] > 0.5, armed, o[K->o_land] > 0.5,
                        (int)lround(o[K->o_code])};
            if (memcmp(f, K->flags, sizeof f)) {
                memcpy(K->flags, f, sizeof f);
                K->flags_changed = 1;
                if (stop == STOP_DONE) stop = STOP_EVENT;
            }
        }
    }
    *done = j;
    return stop;
}

/* Wall time of n calls of a flight-software step on the same inputs, ns per call (bench). */
double kernel_time_step(const void *step, void *state, const double *in, double *out, int n)
{
    fsw_fn fsw = (fsw_fn)step;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (int i = 0; i < n; i++) fsw(in, out, state);
    clock_gettime(CLOCK_MONOTONIC, &b);
    return ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / n;
}

int kernel_sizeof(void) { return (int)sizeof(Kernel); }
