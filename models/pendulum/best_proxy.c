/* pendulum_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = alpha, x[1] = omega */
#include <math.h>

double pendulum_proxy(const double *x)
{
    const double t0 = -1.0;
    const double t1 = 0.5;
    const double t2 = 2.0;
    const double t3 = x[0];
    const double t4 = 0.0;
    const double t5 = t3 - t4;
    const double t6 = 0.31830988618379069;
    const double t7 = t5 * t6;
    const double t8 = x[1];
    const double t9 = 0.0;
    const double t10 = t8 - t9;
    const double t11 = 0.033333333333333333;
    const double t12 = t10 * t11;
    const double t13 = sin(t12);
    const double t14 = t13 + t7;
    const double t15 = t14 * t0;
    const double t16 = t15 * t15;
    const double t17 = 1.4142135623730951;
    const double t18 = t17 * t16;
    const double t19 = t18 * t2;
    const double t20 = t16 * t16 * t16;
    const double t21 = t1 - t19;
    const double t22 = t20 + t7;
    const double t23 = sqrt(fabs(t22));
    const double t24 = t21 * t21;
    const double t25 = t24 - t23;
    return t25;
}
