/* lyap_shim.c -- the Lyapunov solver of flmgen/csrc/care.c (static there) for
 * the tests: X with Acl^T X + X Acl = S, through the real Schur form. */
#include "care.c"

/* X (n x n) from Acl, S (n x n, symmetric); ws is care_workspace_bytes() bytes.
   Returns the status of the Schur factorisation (CARE_OK, CARE_SINGULAR,
   CARE_NO_CONVERGENCE) or CARE_BAD_SIZE; X is written on CARE_OK only. */
int lyap_shim(int n, const double *Acl, const double *S, double *X, care_workspace *ws)
{
    int st;
    if (n < 1 || n > CARE_NMAX || !Acl || !S || !X || !ws)
        return CARE_BAD_SIZE;
    care_workspace_init(ws);
    st = lyap_factor(ws, n, Acl);
    if (st == CARE_OK)
        lyap_apply_inverse(ws, n, S, X);
    return st;
}
