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
    const double t11 = 0.5;
    const double t13 = 3.0;
    const double t14 = 0.0010000000000000002;
    const double t15 = sin(t9);
    const double t16 = t4 + t15;
    const double t17 = sqrt(fabs(t9));
    const double t18 = t16 * t16;
    const double t19 = sqrt(fabs(t16));
    const double t20 = t18 - t14;
    const double t21 = t20 * t11;
    const double t22 = t21 + t13;
    const double t23 = t20 - t17;
    const double t24 = t23 + t19;
    const double t25 = sin(t22);
    const double t27 = t25 * t25;
    const double t28 = sin(t15);
    const double t29 = t24 * t28;
    const double t30 = 0.099833416646828155;
    const double t31 = t29 * t4;
    const double t32 = t31 + t27;
    const double t33 = t30 * t32;
    return t33;
}
