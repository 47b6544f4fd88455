/* gym_acrobot_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = theta1, x[1] = theta2, x[2] = dtheta1, x[3] = dtheta2 */
#include <math.h>

double gym_acrobot_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.0;
    const double t2 = t0 - t1;
    const double t3 = 0.31830988618379069;
    const double t4 = t2 * t3;
    const double t10 = x[2];
    const double t11 = 0.0;
    const double t12 = t10 - t11;
    const double t13 = 0.079577471545947673;
    const double t14 = t12 * t13;
    const double t15 = x[3];
    const double t16 = 0.0;
    const double t17 = t15 - t16;
    const double t18 = 0.035367765131532301;
    const double t19 = t17 * t18;
    const double t20 = 0.5;
    const double t25 = 0.37503610064424914;
    const double t26 = t19 * t25;
    const double t27 = t4 - t14;
    const double t28 = 0.28130415357288674;
    const double t29 = t28 * t26;
    const double t30 = t4 * t27;
    const double t31 = sin(t30);
    const double t32 = sqrt(fabs(t29));
    const double t33 = sin(t31);
    const double t34 = t32 - t20;
    const double t35 = t33 * t34;
    return t35;
}
