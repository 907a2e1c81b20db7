/* The environments' motor-command action: the flight software runs whole (estimator,
   controller, mixer, supervisor), then, while `active`, its four motor commands are replaced
   by the agent's. The kernel still zeroes them when the supervisor has cut the motors (its
   armed output), so the safety rules hold for every action. Called by drone/kernel/kernel.c
   through its flight-software function pointer; the layout of OverrideState is declared once,
   in drone/envs/sim.py (OVERRIDE_FIELDS), and generated into envs_layout.h. */
#include "envs_layout.h"

typedef void (*fsw_fn)(const double *in, double *out, void *state);

void override_step(const double *in, double *out, void *state)
{
    OverrideState *s = (OverrideState *)state;
    ((fsw_fn)s->inner_step)(in, out, s->inner_state);
    if (s->active)
        for (int i = 0; i < 4; i++) out[s->o_motor[i]] = s->cmd[i];
}

int sizeof_OverrideState(void) { return (int)sizeof(OverrideState); }
int sizeof_BatchDrone(void) { return (int)sizeof(BatchDrone); }
