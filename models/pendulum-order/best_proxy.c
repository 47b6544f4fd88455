/* pendulum_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = alpha, x[1] = omega */
#include <math.h>

double pendulum_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.0;
    const double t2 = t0 - t1;
    const double t3 = 0.31830988618379069;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 0.033333333333333333;
    const double t9 = t7 * t8;
    const double t12 = sin(t9);
    const double t13 = t9 + t4;
    const double t14 = t13 - t12;
    const double t15 = sin(t12);
    const double t16 = t15 * t14;
    const double t17 = sqrt(fabs(t16));
    const double t18 = 0.59999999999999998;
    const double t19 = t17 + t18;
    const double t20 = t19 * t19 * t19;
    const double t21 = sqrt(fabs(t13));
    const double t22 = t20 - t21;
    return t22;
}
