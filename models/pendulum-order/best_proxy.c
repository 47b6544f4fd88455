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
    const double t10 = -1.0;
    const double t13 = 1.0;
    const double t15 = sin(t9);
    const double t16 = t4 + t4;
    const double t17 = t9 - t15;
    const double t18 = t15 + t16;
    const double t19 = t18 + t9;
    const double t20 = sqrt(fabs(t19));
    const double t21 = sqrt(fabs(t17));
    const double t24 = t20 * t13;
    const double t25 = 0.85182694466899278;
    const double t26 = sqrt(fabs(t21));
    const double t27 = t24 * t25;
    const double t28 = t4 * t4 * t4;
    const double t29 = t27 - t28;
    const double t30 = 0.59999999999999998;
    const double t31 = 0.70710678118654757;
    const double t32 = t31 * t29;
    const double t33 = t32 + t13;
    const double t34 = t33 - t26;
    const double t35 = t34 * t10;
    const double t36 = t30 * t35;
    return t36;
}
