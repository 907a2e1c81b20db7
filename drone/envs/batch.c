/* The batched environment's step: one control cycle of each of n drones per call, each a
   Kernel of drone/kernel (its kernel_run, called through its address: one loop, no Python per
   drone), then each drone's observation gathered from its Kernel struct (the readings the
   flight software gets next cycle, the chosen estimate outputs, the chosen truth values).
   BatchDrone's layout is declared once in drone/envs/sim.py (BATCH_FIELDS), the Kernel's in
   drone/kernel/layout.py; both headers are generated. */
#include <string.h>
#include "kernel_layout.h"
#include "envs_layout.h"

typedef int (*run_fn)(Kernel *K, void *m, void *d, int k0, int n, const double *sp,
                      const double *gust_noise, const double *noise, double *rows, int row_len,
                      int *done);

/* act: n x n_act actions, already within their bounds; cols[j] >= 0: the setpoint column
   action j sets (in sp, n x SETPOINT_COLS); cols[j] < 0: slot -cols[j] - 1 of the drone's
   command array (the motor override's commands, or the rate controller's command states).
   obs: n x (N_READ + n_est + n_truth). stop[i]: kernel_run's stop reason, code[i]: the
   supervisor's code. Drones with skip set are left alone. */
void batch_step(void *run_addr, int n, BatchDrone *dr, const double *act, int n_act,
                const int *cols, double *sp, double *rows, int row_len, const int *est_idx,
                int n_est, const int *truth_idx, int n_truth, double *obs, int *stop, int *code)
{
    run_fn run = (run_fn)run_addr;
    int dim = N_READ + n_est + n_truth;
    for (int i = 0; i < n; i++) {
        BatchDrone *b = dr + i;
        if (b->skip) { stop[i] = 0; code[i] = 0; continue; }
        Kernel *K = (Kernel *)b->kernel;
        double *s = sp + (size_t)i * SETPOINT_COLS;
        const double *a = act + (size_t)i * n_act;
        for (int j = 0; j < n_act; j++) {
            if (cols[j] >= 0) s[cols[j]] = a[j];
            else ((double *)b->cmd)[-cols[j] - 1] = a[j];
        }
        int done = 0;
        stop[i] = run(K, b->m, b->d, b->k, 1, s, (const double *)b->gust,
                      (const double *)b->noise, rows + (size_t)i * row_len, row_len, &done);
        b->k += 1;
        if (b->noise) b->noise = (double *)b->noise + NOISE_COLS;
        if (b->gust) b->gust = (double *)b->gust + GUST_NOISE_COLS;
        double *o = obs + (size_t)i * dim;
        memcpy(o, K->prev, sizeof(double) * N_READ);
        for (int j = 0; j < n_est; j++) o[N_READ + j] = K->vals[V_OUT + est_idx[j]];
        for (int j = 0; j < n_truth; j++) o[N_READ + n_est + j] = K->vals[V_TRUTH + truth_idx[j]];
        code[i] = K->flags[3];
    }
}
