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
    const double t11 = 0.5;
    const double t12 = 2.0;
    const double t14 = 1.0;
    const double t15 = t14 + t4;
    const double t16 = sin(t9);
    const double t17 = t12 - t15;
    const double t18 = t16 + t4;
    const double t19 = t18 * t18 * t18;
    const double t20 = t17 - t18;
    const double t21 = t11 + t19;
    const double t22 = sin(t21);
    const double t23 = t20 + t22;
    const double t24 = sqrt(fabs(t23));
    const double t25 = sqrt(fabs(t24));
    return t25;
}
