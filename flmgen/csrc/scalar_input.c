/*
 * scalar_input.c -- TEMPORARY: the unified functions of scalar_input.h over a single-link model generated
 * with a scalar torque (its NAME_*_scalar functions). Compiled with the flags of scalar_input.h: NAME_f
 * always, NAME_g, NAME_jacobian, NAME_output and NAME_tip_deflection with -DSI_FUNCTIONS, the filter
 * steps with -DSI_STEP.
 */
#ifdef SI_PARAMETRIC
#define SI_C c,
#else
#define SI_C
#endif

int (SI(_f))(SI_CONSTS const double *x, const double *u, double *xdot)
{
    return SI(_f)(SI_C x, u[0], xdot);
}

#ifdef SI_FUNCTIONS
/* g(x) is the input column of the SDC pair, B(x) = M(q)^-1 e_1 interleaved */
int (SI(_g))(SI_CONSTS const double *x, double *G)
{
    double A[SI(_N_STATES) * SI(_N_STATES)];
    return SI(_sdc)(SI_C x, 1.0, A, G);
}

int (SI(_jacobian))(SI_CONSTS const double *x, const double *u, double *A, double *B)
{
    return SI(_jacobian)(SI_C x, u[0], A, B);
}

void (SI(_output))(SI_CONSTS const double *x, double *y)
{
    y[0] = SI(_output)(SI_C x);
}

void (SI(_tip_deflection))(SI_CONSTS const double *x, double *d)
{
    d[0] = SI(_tip_deflection)(SI_C x);
}
#endif

#ifdef SI_STEP
int (SI(_kf_derivative))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y,
                         SI(_kf_workspace) *ws, double *xhat_dot)
{
    return SI(_kf_derivative)(cfg, xhat, u[0], y, ws, xhat_dot);
}

int (SI(_kf_step))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y, double dt,
                   SI(_kf_workspace) *ws, double *xhat_next)
{
    return SI(_kf_step)(cfg, xhat, u[0], y, dt, ws, xhat_next);
}

int (SI(_kf_propagate))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y, double dt,
                        SI(_kf_workspace) *ws, double *xhat_next)
{
    return SI(_kf_propagate)(cfg, xhat, u[0], y, dt, ws, xhat_next);
}
#endif
