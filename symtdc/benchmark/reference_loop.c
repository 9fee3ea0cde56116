/*
 * The paper's 10 s closed loop written by hand in C, without CasADi: the yardstick of
 * `symtdc bench` (docs/performance.md).
 *
 *   plant       eq. (48) as printed (symtdc model "printed"), f = Fc sign(dq), the
 *               paper's arm m = (0.5, 0.5), l = (1, 0.8), g = 9.8, Fc = (0.02, 0.02)
 *   integrator  classical RK4, 4 steps per sample of h = 1 ms, torque held (ZOH)
 *   reference   q_d = sin(2 pi t) on both joints, computed inside the loop
 *   sensing     ideal: the true sampled q and dq, and the plant's acceleration at the end
 *               of the last interval under the torque applied over it
 *   controller  "tdc": conventional TDC, eq. (6), with the paper's gains;
 *               "velocity-free": the proposed control, eq. (21): adaptive gradient
 *               estimator (eq. (14) read with eps = dDelta/dt) on the observer (18) with
 *               -L2 e_x1, F = the delayed acceleration, one explicit Euler step per
 *               sample, velocity estimate x2 + T x1 (docs/choices.md)
 *
 * Per run it accumulates the metrics symtdc reports (e_abs_min/max, e_rms, tau_abs_max,
 * tau_tv, tau_chatter over the samples t_k, k = 0 .. N-1) and checks divergence (|q|,
 * |dq| beyond 1e3 or non-finite, tau non-finite) after every sample, as simulate() does;
 * it stores no trajectory.
 *
 * Usage: reference_loop {tdc|velocity-free} [runs=1] [time=10]
 * Prints one JSON object: the metrics of the last run, and the wall and CPU time of each
 * run (median, min, total) measured inside the program, so process start is not counted.
 *
 * Parameters and gains are read from globals that main() may change, not compile-time
 * constants, so the compiler cannot fold them (symtdc's step takes them as inputs too).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define H 1e-3
#define SUBSTEPS 4
#define LIMIT 1e3

typedef struct {
  double m1, m2, l1, l2, g, Fc1, Fc2;
} Arm;

typedef struct {
  double e_abs_min[2], e_abs_max[2], e_sumsq[2], tau_abs_max[2], tau_tv[2], tau_dsq[2];
  double tau_last[2];
  long count;
  int diverged;
  double diverged_at;
} Metrics;

static Arm arm = {0.5, 0.5, 1.0, 0.8, 9.8, 0.02, 0.02};

/* conventional TDC, section 5 */
static double tdc_Mbar[2] = {0.5, 0.4}, tdc_KD[2] = {80.0, 60.0}, tdc_KP[2] = {200.0, 180.0};

/* velocity-free control and observer, section 5 */
static double vf_Mbar[2] = {0.05, 0.04}, vf_KS[2] = {5.0, 10.0};
static double vf_beta = 20.0, vf_alpha = 20.0, vf_psi = 1e-3;
static double ob_T[2] = {0.01, 0.1}, ob_L1[2] = {1.0, 1.0}, ob_L2[2] = {1e-3, 1e-3};
static double ob_chi[2] = {1e-4, 1e-4};
static double ob_k1 = 1e-4, ob_k2 = 1.0, ob_k3 = 3.0, ob_gamma = 0.5;

static double sgn(double x) { return (double)((x > 0) - (x < 0)); }

/* forward dynamics of eq. (48) as printed: M ddq = tau - C dq - G - f, by LDL^T */
static void fd(const Arm* a, const double x[4], const double tau[2], double ddq[2]) {
  double c2 = cos(x[1]), s2 = sin(x[1]), c12 = cos(x[0] + x[1]);
  double m2l1l2 = a->m2 * a->l1 * a->l2, m2l2l2 = a->m2 * a->l2 * a->l2;
  double M11 = (a->m1 + a->m2) * a->l1 * a->l1 + m2l2l2 + 2.0 * m2l1l2 * c2;
  double M12 = m2l2l2 * c2; /* as printed */
  double M22 = m2l2l2;
  double C11 = -m2l1l2 * x[3] * s2;
  double C12 = -m2l1l2 * x[2] * x[3] * s2; /* as printed */
  double C21 = m2l1l2 * x[2] * s2;
  double G1 = ((a->m1 + a->m2) * a->l1 * c2 + a->m2 * a->l2 * c12) * a->g; /* cos q2 */
  double G2 = a->m2 * a->l2 * c12 * a->g;
  double b1 = tau[0] - (C11 * x[2] + C12 * x[3]) - G1 - a->Fc1 * sgn(x[2]);
  double b2 = tau[1] - C21 * x[2] - G2 - a->Fc2 * sgn(x[3]);
  double L21 = M12 / M11, D2 = M22 - L21 * L21 * M11;
  double y2 = b2 - L21 * b1;
  ddq[1] = y2 / D2;
  ddq[0] = b1 / M11 - L21 * ddq[1];
}

static void ode(const Arm* a, const double x[4], const double tau[2], double dx[4]) {
  dx[0] = x[2];
  dx[1] = x[3];
  fd(a, x, tau, dx + 2);
}

/* one sample: RK4 x SUBSTEPS with tau held, then the acceleration at the end */
static void plant(const Arm* a, double x[4], const double tau[2], double acc[2]) {
  const double dt = H / SUBSTEPS;
  double k1[4], k2[4], k3[4], k4[4], xs[4];
  int s, i;
  for (s = 0; s < SUBSTEPS; ++s) {
    ode(a, x, tau, k1);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + 0.5 * dt * k1[i];
    ode(a, xs, tau, k2);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + 0.5 * dt * k2[i];
    ode(a, xs, tau, k3);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + dt * k3[i];
    ode(a, xs, tau, k4);
    for (i = 0; i < 4; ++i) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
  fd(a, x, tau, acc);
}

static void metrics_init(Metrics* m) {
  int i;
  memset(m, 0, sizeof *m);
  for (i = 0; i < 2; ++i) m->e_abs_min[i] = INFINITY;
}

static void metrics_add(Metrics* m, const double e[2], const double tau[2]) {
  int i;
  for (i = 0; i < 2; ++i) {
    double ae = fabs(e[i]);
    if (ae < m->e_abs_min[i]) m->e_abs_min[i] = ae;
    if (ae > m->e_abs_max[i]) m->e_abs_max[i] = ae;
    m->e_sumsq[i] += e[i] * e[i];
    if (fabs(tau[i]) > m->tau_abs_max[i]) m->tau_abs_max[i] = fabs(tau[i]);
    if (m->count > 0) {
      double d = tau[i] - m->tau_last[i];
      m->tau_tv[i] += fabs(d);
      m->tau_dsq[i] += d * d;
    }
    m->tau_last[i] = tau[i];
  }
  m->count++;
}

static int bad(const double x[4], const double tau[2]) {
  int i;
  for (i = 0; i < 4; ++i)
    if (!isfinite(x[i]) || fabs(x[i]) > LIMIT) return 1;
  return !isfinite(tau[0]) || !isfinite(tau[1]);
}

/* the reference q_d = sin(2 pi t) and its derivatives at t */
static void reference(double t, double r[3]) {
  const double w = 2.0 * 3.14159265358979323846;
  double s = sin(w * t), c = cos(w * t);
  r[0] = s;
  r[1] = w * c;
  r[2] = -w * w * s;
}

/* Start of every run: q(0) = q_d(0) = 0, dq(0) = 0, zeroed controller memory, and the
 * stored acceleration reading a_prev(0) = fd(x(0), tau = 0), the plant's acceleration at
 * the initial state under the zero torque that the zeroed torque memory says was applied
 * before t = 0. symtdc starts it the same way (ClosedLoop.initial_state). */
static void start(const Arm* a, double x[4], double acc[2]) {
  const double zero[2] = {0.0, 0.0};
  double r[3];
  reference(0.0, r);
  x[0] = r[0];
  x[1] = r[0];
  x[2] = 0.0;
  x[3] = 0.0;
  fd(a, x, zero, acc);
}

/* conventional TDC, eq. (6), L = h:
 * tau_k = tau_{k-1} - Mbar a_prev + Mbar (ddq_d + KD (dq_d - dq) + KP (q_d - q)) */
static void run_tdc(long N, Metrics* m) {
  double x[4], acc[2], tau[2] = {0.0, 0.0}, r[3], e[2];
  long k;
  int i;
  start(&arm, x, acc);
  metrics_init(m);
  for (k = 0; k < N; ++k) {
    reference(k * H, r);
    for (i = 0; i < 2; ++i) {
      double desired = r[2] + tdc_KD[i] * (r[1] - x[2 + i]) + tdc_KP[i] * (r[0] - x[i]);
      tau[i] = tau[i] - tdc_Mbar[i] * acc[i] + tdc_Mbar[i] * desired;
      e[i] = r[0] - x[i];
    }
    metrics_add(m, e, tau);
    plant(&arm, x, tau, acc);
    if (bad(x, tau)) {
      m->diverged = 1;
      m->diverged_at = (k + 1) * H;
      return;
    }
  }
}

/* the velocity-free control, eq. (21), on the observer (18) (header comment) */
static void run_velocity_free(long N, Metrics* m) {
  double x[4], acc[2], tau[2] = {0.0, 0.0}, r[3], e[2];
  double xh1[2], xh2[2], ddqh[2] = {0.0, 0.0}, int_e[2] = {0.0, 0.0}, K[2] = {0.0, 0.0};
  double delta_prev[2] = {0.0, 0.0};
  long k;
  int i;
  start(&arm, x, acc);
  metrics_init(m);
  for (i = 0; i < 2; ++i) { /* first step: xh1 = q_0, xh2 = -T q_0 (estimate dq = 0) */
    xh1[i] = x[i];
    xh2[i] = -ob_T[i] * x[i];
  }
  for (k = 0; k < N; ++k) {
    reference(k * H, r);
    for (i = 0; i < 2; ++i) {
      double q = x[i], T = ob_T[i];
      double KP = vf_beta * vf_KS[i], KD = vf_KS[i] + vf_beta;
      double dqh = xh2[i] + T * xh1[i];
      double ee = r[0] - q, de = r[1] - dqh, delta, S, desired, ex, v1, v2, d1, d2;
      int_e[i] += H * ee;
      delta = de + KD * ee + KP * int_e[i];
      S = de + vf_KS[i] * ee;
      if (k == 0) delta_prev[i] = delta;
      K[i] = fmax(0.0, K[i] + H * vf_psi / vf_alpha * fabs(S) - (delta - delta_prev[i]));
      delta_prev[i] = delta;
      desired = r[2] + KD * (r[1] - dqh) + KP * ee;
      tau[i] = tau[i] - vf_Mbar[i] * ddqh[i] + vf_Mbar[i] * (desired + K[i] * delta);
      e[i] = ee;
      /* observer over [t_k, t_k+1), F = the delayed acceleration reading */
      ex = xh1[i] - q;
      v1 = -ob_k1 * sgn(ex);
      v2 = ob_k2 * v1 + ob_k3 * pow(fabs(v1), ob_gamma) * sgn(v1);
      d1 = T * xh1[i] + xh2[i] - ob_L1[i] * ex + v1;
      d2 = acc[i] - T * xh2[i] - T * T * xh1[i] - ob_L2[i] * ex + v2 + ob_chi[i] * sgn(v1);
      ddqh[i] = d2 + T * d1;
      xh1[i] += H * d1;
      xh2[i] += H * d2;
    }
    metrics_add(m, e, tau);
    plant(&arm, x, tau, acc);
    if (bad(x, tau)) {
      m->diverged = 1;
      m->diverged_at = (k + 1) * H;
      return;
    }
  }
}

static double clock_s(clockid_t id) {
  struct timespec ts;
  clock_gettime(id, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double now(void) { return clock_s(CLOCK_MONOTONIC); }
static double cpu(void) { return clock_s(CLOCK_PROCESS_CPUTIME_ID); }

static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

static void print_vec(const char* name, const double v[2], int last) {
  printf("  \"%s\": [%.17g, %.17g]%s\n", name, v[0], v[1], last ? "" : ",");
}

int main(int argc, char** argv) {
  const char* which = argc > 1 ? argv[1] : "tdc";
  long runs = argc > 2 ? atol(argv[2]) : 1, N, j;
  double T = argc > 3 ? atof(argv[3]) : 10.0, total, total_cpu, *secs, *cpus, rms[2], chatter[2];
  void (*run)(long, Metrics*);
  Metrics m;
  int i;
  if (strcmp(which, "tdc") == 0) {
    run = run_tdc;
  } else if (strcmp(which, "velocity-free") == 0) {
    run = run_velocity_free;
  } else {
    fprintf(stderr, "reference_loop: controller must be tdc or velocity-free, got %s\n", which);
    return 2;
  }
  if (runs < 1 || !(T > 0)) {
    fprintf(stderr, "reference_loop: runs >= 1 and time > 0 expected\n");
    return 2;
  }
  N = (long)floor(T / H + 0.5);
  secs = malloc(runs * sizeof *secs);
  cpus = malloc(runs * sizeof *cpus);
  if (!secs || !cpus) return 1;
  total = now();
  total_cpu = cpu();
  for (j = 0; j < runs; ++j) {
    double t0 = now(), c0 = cpu();
    run(N, &m);
    secs[j] = now() - t0;
    cpus[j] = cpu() - c0;
  }
  total = now() - total;
  total_cpu = cpu() - total_cpu;
  qsort(secs, runs, sizeof *secs, cmp);
  qsort(cpus, runs, sizeof *cpus, cmp);
  for (i = 0; i < 2; ++i) {
    rms[i] = sqrt(m.e_sumsq[i] / m.count);
    chatter[i] = m.count > 1 ? sqrt(m.tau_dsq[i] / (m.count - 1)) : NAN;
  }
  printf("{\n  \"controller\": \"%s\",\n  \"runs\": %ld,\n  \"samples\": %ld,\n", which, runs, N);
  printf("  \"diverged\": %s,\n  \"count\": %ld,\n", m.diverged ? "true" : "false", m.count);
  print_vec("e_abs_min", m.e_abs_min, 0);
  print_vec("e_abs_max", m.e_abs_max, 0);
  print_vec("e_rms", rms, 0);
  print_vec("tau_abs_max", m.tau_abs_max, 0);
  print_vec("tau_tv", m.tau_tv, 0);
  print_vec("tau_chatter", chatter, 0);
  printf("  \"median_s\": %.9g,\n  \"min_s\": %.9g,\n  \"total_s\": %.9g,\n", secs[runs / 2],
         secs[0], total);
  printf("  \"median_cpu_s\": %.9g,\n  \"min_cpu_s\": %.9g,\n  \"total_cpu_s\": %.9g\n}\n",
         cpus[runs / 2], cpus[0], total_cpu);
  free(secs);
  free(cpus);
  return 0;
}
