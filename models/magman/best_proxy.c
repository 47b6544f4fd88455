/* magman_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = y, x[1] = v */
#include <math.h>

double magman_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.025000000000000001;
    const double t2 = t0 - t1;
    const double t3 = 40.0;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 2.5;
    const double t9 = t7 * t8;
    const double t11 = 2.0;
    const double t12 = t4 + t9;
    const double t13 = t12 * t12;
    const double t14 = t13 - t11;
    const double t15 = 0.010000000000000002;
    const double t16 = t15 + t4;
    const double t17 = t16 * t16;
    const double t18 = t14 - t12;
    const double t19 = t17 * t17;
    const double t20 = t18 + t19;
    const double t21 = sin(t20);
    const double t22 = t4 + t9;
    const double t23 = t21 * t22;
    return t23;
}
