/* The flight loop's fixed skeleton in C: chunking, calling MuJoCo (mj_step, mj_ray), reading
   and writing its arrays, the flight software (a generated function), the frame's rows.

   No plant formula is written here: every per-cycle plant, actuator, battery, aero, wind and
   sensor computation is a function of drone/model/cycle.py (plus the user's effects,
   drone/model/effects.py), which the Python engine runs and firmware_gen/pyc.py translates into
   kernel_plant.h (py_*), in Python's operation order; the struct and its layouts come from
   drone/kernel/layout.py (kernel_layout.h). So with the same inputs both engines compute the same
   doubles (tests/test_kernel.py checks whole flights bit for bit).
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

/* --- kinematics, truth and sensors: drone.model.cycle's, generated ------------------------- */
static void kinematics(Kernel *K, const mjData *d)
{
    py_kinematics(d->qpos + K->qadr, d->qvel + K->dadr, K->com_body, K->sub_off, K->kin);
}

void kernel_truth(Kernel *K, const mjModel *m, const mjData *d)
{
    (void)m;
    double ang[4];
    kinematics(K, d);
    for (int i = 0; i < 4; i++) ang[i] = d->qpos[K->prop_qadr[i]];
    py_truth(d->time, d->qpos + K->qadr, K->kin, d->sensordata, K->acc_adr, K->sonar_adr,
             K->frd_sign, py_pack_voltage(K->bat_state, K->bat, K->bat_soc, K->bat_shape, N_BAT),
             K->bat_state[0], K->spin, K->omega, ang, K->vals + V_TRUTH);
}

static void measure(Kernel *K, const double *n, double *out)
{
    py_measure(K->vals + V_TRUTH, n, K->bias, K->std, K->sens, K->sens_state, out);
}

static const double IDEAL[NOISE_COLS] = NOISE_IDEAL;  /* drone.model.cycle.NOISE_IDEAL */
static const mjtByte NO_GROUND_GROUPS[6] = {1, 1, 0, 0, 0, 0};

/* --- plant: one control period (Plant.set_commands, the same calls in the same order) ------ */
static void set_commands(Kernel *K, const mjModel *m, mjData *d, const double *cmd, int armed)
{
    kinematics(K, d);
    const double *k = K->kin;
    double thrust[4], gains[4] = {1.0, 1.0, 1.0, 1.0}, prop_w[4];
    if (py_ground_effect_on(k, K->ground_effect, K->ge_ceiling)) {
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
    for (int i = 0; i < 4; i++) prop_w[i] = d->qvel[K->prop_dof[i]];
    double *f = d->xfrc_applied + 6 * K->body;
    py_plant_period(cmd, armed, K->dt, k, gains, prop_w, K->wind, K->turb, K->mot, K->tab_cmd,
                    K->tab_hz, K->tab_thrust, K->n_table, K->bat, K->bat_soc, K->bat_shape, N_BAT,
                    K->motor_gain, K->spin, K->prop_izz, K->drag, K->drag_xy, K->drag_z, K->omega,
                    K->bat_state, thrust, d->ctrl, f);
    if (K->effects) {  /* drone.model.effects: the user's plant effects, generated */
        if (!K->drag) memset(f, 0, 6 * sizeof(double));
        plant_effects(k, d->time, K->effect_p, d->ctrl, f);
    }
}

/* --- the air (DrydenWind.step): this period's gust and rotor factors, then they advance -- */
static void dryden_step(Kernel *K, const double *n)
{
    py_frd_to_world(K->frd_sign, K->dr_out, K->wind);  /* the drag's air velocity: MuJoCo axes */
    py_dryden_step(K->dr_u, K->dr_lat, K->dr_ver, K->dr_x, n, K->dr_out);
    py_rotor_turbulence(K->turb_c, K->turb_x, n, K->turb);  /* the rotors' inflow */
}

/* Plant.state_finite: drone.model.cycle.state_finite, generated */
static int state_finite(const mjModel *m, const mjData *d)
{
    return py_state_finite(d->qpos, m->nq, d->qvel, m->nv);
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
   gust_noise[j] (GUST_NOISE_COLS normals of the air: gusts, rotors; unused without it),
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
    /* MuJoCo's profiling timers (mjData.timer) off while the kernel steps: the mujoco Python
       package installs a clock as mjcb_time, which costs about a quarter of each mj_step of
       this model and never changes the state (drone.model.plant.mujoco_timers_off) */
    mjfTime *timer = (mjfTime *)K->mjcb_time, saved = timer ? *timer : NULL;
    if (timer) *timer = NULL;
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
           in the last step only (the state is the same either way), collision detection only where
           a contact can occur (Plant.advance: the same state either way); a non-finite state is
           never stepped (MuJoCo 4.1 can crash in collision on one): health() then stops */
        {
            int base = m->opt.disableflags;
            for (int i = 0; i < K->n_sub && state_finite(m, d); i++) {
                m->opt.disableflags = py_step_flags(i, K->n_sub, base, mjDSBL_SENSOR,
                                                    d->qpos[K->qadr + 2], K->free_z,
                                                    K->free_flags);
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
    if (timer) *timer = saved;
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
