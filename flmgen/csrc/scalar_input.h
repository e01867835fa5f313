/*
 * scalar_input.h -- TEMPORARY: the unified C API (u[NU], y[NL]) over a single-link model generated with a
 * scalar torque (flmgen/model/scalar_input.py adds it, with scalar_input.c, to every build of such a model:
 * -include scalar_input.h -DSI_PREFIX=NAME -DSI_MODEL_H='"NAME.h"' [-DSI_FUNCTIONS] [-DSI_STEP
 * -DSI_SDRE_H='"NAME_sdre.h"'] [-DSI_PARAMETRIC], and -D'NAME_fn(...)=NAME_fn_scalar(__VA_ARGS__)' for every function whose signature
 * differs). The model's own functions are thus NAME_*_scalar; this header declares the unified ones,
 * which callers write in parentheses, (NAME_f)(x, u, xdot), so that the renaming macros leave them alone.
 * Delete it with flmgen/model/scalar_input.py once every model has the unified API.
 */
#ifndef FLMGEN_SCALAR_INPUT_H
#define FLMGEN_SCALAR_INPUT_H

#include SI_MODEL_H
#ifdef SI_STEP
#include SI_SDRE_H
#endif

#define SI_CAT_(a, b) a##b
#define SI_CAT(a, b) SI_CAT_(a, b)
#define SI(x) SI_CAT(SI_PREFIX, x)

#ifdef SI_PARAMETRIC
#define SI_CONSTS const SI(_consts) *c,
#else
#define SI_CONSTS
#endif

int (SI(_f))(SI_CONSTS const double *x, const double *u, double *xdot);
int (SI(_g))(SI_CONSTS const double *x, double *G);
int (SI(_jacobian))(SI_CONSTS const double *x, const double *u, double *A, double *B);
void (SI(_output))(SI_CONSTS const double *x, double *y);
void (SI(_tip_deflection))(SI_CONSTS const double *x, double *d);
#ifdef SI_STEP
int (SI(_kf_derivative))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y,
                         SI(_kf_workspace) *ws, double *xhat_dot);
int (SI(_kf_step))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y, double dt,
                   SI(_kf_workspace) *ws, double *xhat_next);
int (SI(_kf_propagate))(const SI(_kf_config) *cfg, const double *xhat, const double *u, const double *y, double dt,
                        SI(_kf_workspace) *ws, double *xhat_next);
#endif

#endif
