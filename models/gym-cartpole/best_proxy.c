/* gym_cartpole_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = x, x[1] = x_dot, x[2] = theta, x[3] = theta_dot */
#include <math.h>

double gym_cartpole_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.0;
    const double t2 = t0 - t1;
    const double t3 = 0.20833333333333334;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 0.20000000000000001;
    const double t9 = t7 * t8;
    const double t10 = x[2];
    const double t11 = 0.0;
    const double t12 = t10 - t11;
    const double t13 = 2.3873241463784303;
    const double t14 = t12 * t13;
    const double t15 = x[3];
    const double t16 = 0.0;
    const double t17 = t15 - t16;
    const double t18 = 0.20000000000000001;
    const double t19 = t17 * t18;
    const double t20 = 0.5;
    const double t21 = 1.0;
    const double t23 = 0.14112000805986721;
    const double t24 = t20 * t9;
    const double t25 = t23 - t24;
    const double t26 = t25 * t25 * t25;
    const double t27 = sin(t4);
    const double t28 = t19 - t21;
    const double t29 = t27 + t26;
    const double t30 = t29 + t19;
    const double t31 = t9 - t14;
    const double t32 = t31 * t30;
    const double t33 = sqrt(fabs(t28));
    const double t34 = t33 - t20;
    const double t35 = t34 * t32;
    const double t36 = t20 * t35;
    return t36;
}
