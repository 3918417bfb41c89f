/* The time-to-go field's semi-Lagrangian HJB solver, compiled (apf_ocp/zermelo/kernel.py builds
 * and calls it; apf_ocp/zermelo/hjb.py is the NumPy path that computes the same numbers).
 *
 *   T_i = min over headings a of [ cost_i tau + T(x_i + tau (U_i + V(a) a)) ]
 *
 * apf_zermelo_feet:   for one sweep axis, each node and each of the nh headings, the step tau [s]
 *                     (times the running cost) plus the goal's cone correction T0(foot) - bilinear T0
 *                     (T0 the uniform-current time in the goal's current, hjb.factored_cone; cone =
 *                     {on, goal x, goal y, current u, current v, n, the n + 1 speeds over the diamond
 *                     angle}, cone_nodes T0 at the nodes), the
 *                     foot's bilinear corner (flat index) and weights;
 *                     the rule of hjb._feet, written out in the same operations, stored line by
 *                     line along the sweep: (ny, nx, nh) for rows (axis 0), (nx, ny, nh) for columns.
 * apf_zermelo_sweeps: Gauss-Seidel line sweeps (rows up, rows down, columns up, columns down), each
 *                     line updated from the T before it (Jacobi along the line), a line skipped while
 *                     neither it nor its neighbours changed, the minimum over the headings refined at
 *                     the vertex of the parabola through the best one and its neighbours (the speed at
 *                     the refined heading by linear interpolation in a periodic table), stopped when
 *                     a sweep changes no reachable T by more than tol (1 + max T); hjb._numpy_sweeps.
 *
 * Plain C99, no compiler extensions; built with -O2 -std=c99 -ffp-contract=off (no fused
 * multiply-add, no -ffast-math), so each expression rounds as NumPy's does.
 * Arrays are C-contiguous: grid (ny, nx); feet as above, so a sweep reads them in order. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define UNREACHABLE 1e9

static double clip(double value, double lo, double hi)
{
    return value < lo ? lo : (value > hi ? hi : value);
}

static double smaller(double a, double b)
{
    return b < a ? b : a;
}

/* bilinear blend of the four corners at c, capped at UNREACHABLE (hjb._blend) */
static inline double blend(const double *T, int64_t c, int64_t nx, double sx, double sy)
{
    double value = (1 - sx) * ((1 - sy) * T[c] + sy * T[c + nx]) + sx * ((1 - sy) * T[c + 1] + sy * T[c + nx + 1]);
    return smaller(value, UNREACHABLE);
}

/* the speed [m/s] at heading theta [rad] in [-2 pi, 4 pi): linear in the table of ntable + 1 speeds at
 * 2 pi j / ntable (hjb.tabulated_speed) */
static double speed_at(const double *table, int64_t ntable, double table_scale, double theta)
{
    double position = theta * table_scale;
    int64_t i;
    double w;
    if (position < 0)
        position += (double)ntable;
    else if (position >= (double)ntable)
        position -= (double)ntable;
    i = (int64_t)floor(position);
    i = i < 0 ? 0 : (i > ntable - 1 ? ntable - 1 : i);
    w = position - (double)i;
    return table[i] + w * (table[i + 1] - table[i]);
}

/* the direction of (dx, dy) as a position in [0, 4] on the diamond |x| + |y| = 1 (hjb.diamond_angle) */
static double diamond_angle(double dx, double dy)
{
    double s = fabs(dx) + fabs(dy);
    if (!(s > 0))
        return 0.0;
    if (dy >= 0)
        return dx >= 0 ? dy / s : 1.0 + (-dx) / s;
    return dx < 0 ? 2.0 + (-dy) / s : 3.0 + dx / s;
}

/* the speed [m/s] at diamond position p, linear in the cone's table of n + 1 speeds at 4 j / n
 * (cone = {on, gx, gy, cu, cv, n, speeds...}; hjb.diamond_speed); a table of one speed: that speed */
static double diamond_speed(const double *cone, double p)
{
    int64_t n = (int64_t)cone[5], i;
    const double *table = cone + 6;
    double position = p * ((double)n / 4.0);
    i = (int64_t)floor(position);
    i = i < 0 ? 0 : (i > n - 1 ? n - 1 : i);
    return table[i] + (position - (double)i) * (table[i + 1] - table[i]);
}

/* T0 [s] at (px, py): the least root of |d - c T| = V T in the goal's current (hjb.cone_time); 0 when off */
static double cone_time(const double *cone, double px, double py)
{
    double dx, dy, speed, a, b, d2, root;
    if (!(cone[0] > 0))
        return 0.0;
    dx = cone[1] - px;
    dy = cone[2] - py;
    speed = diamond_speed(cone, diamond_angle(dx, dy));
    a = speed * speed - (cone[3] * cone[3] + cone[4] * cone[4]);
    b = dx * cone[3] + dy * cone[4];
    d2 = dx * dx + dy * dy;
    root = sqrt(b * b + a * d2);
    return b > 0 ? d2 / (b + root) : (root - b) / a;
}

/* the foot point's fractional grid position (fx, fy) -> corner index and weights; 0 when off the grid */
static int stencil(double fx, double fy, int64_t nx, int64_t ny, int64_t *corner, double *sx, double *sy)
{
    int64_t i, j;
    if (!(isfinite(fx) && isfinite(fy) && fx >= 0 && fx <= (double)(nx - 1) && fy >= 0 && fy <= (double)(ny - 1)))
        return 0;
    i = (int64_t)floor(fx);
    j = (int64_t)floor(fy);
    i = i < 0 ? 0 : (i > nx - 2 ? nx - 2 : i);
    j = j < 0 ? 0 : (j > ny - 2 ? ny - 2 : j);
    *corner = j * nx + i;
    *sx = clip(fx - (double)i, 0.0, 1.0);
    *sy = clip(fy - (double)j, 0.0, 1.0);
    return 1;
}

void apf_zermelo_feet(int64_t nx, int64_t ny, int64_t nh, int64_t axis,
                      const double *x, const double *y, const double *u, const double *v, const double *cost,
                      const double *vx_h, const double *vy_h,
                      const double *cone, const double *cone_nodes, double hx, double hy, double reach,
                      double *tau, int64_t *corner, double *sx, double *sy)
{
    int64_t row, col, h;
    for (row = 0; row < ny; row++) {
        for (col = 0; col < nx; col++) {
            int64_t node = row * nx + col, slot = axis == 0 ? node : col * ny + row;
            for (h = 0; h < nh; h++) {
                int64_t k = slot * nh + h;
                double gx = u[node] + vx_h[h];
                double gy = v[node] + vy_h[h];
                double g = sqrt(gx * gx + gy * gy);
                double t = axis == 0 ? hy / fabs(gy) : hx / fabs(gx);
                double px, py;
                t = smaller(t, reach / g);
                px = x[col] + t * gx;
                py = y[row] + t * gy;
                if (g > 1e-9 && stencil((px - x[0]) / hx, (py - y[0]) / hy, nx, ny, &corner[k], &sx[k], &sy[k])) {
                    double correction = cone_time(cone, px, py)
                                        - blend(cone_nodes, corner[k], nx, sx[k], sy[k]);
                    tau[k] = t * cost[node] + correction;
                } else {  /* hjb._feet: the stencil of the point (0, 0), never used */
                    stencil(0.0, 0.0, nx, ny, &corner[k], &sx[k], &sy[k]);
                    tau[k] = UNREACHABLE;
                }
            }
        }
    }
}

typedef struct {
    int64_t nx, ny, nh, ntable;
    const double *x, *y, *u, *v, *cost, *cone, *cone_nodes;
    const int64_t *fixed;
    const double *tau[2], *sx[2], *sy[2];
    const int64_t *corner[2];
    const double *table;
    double table_scale, hx, hy, reach, step;
} Problem;

/* cost tau + T(foot) at the refined heading theta from node (row, col), across axis, T(foot) factored
 * (hjb._candidates) */
static double candidate(const Problem *p, const double *T, int64_t row, int64_t col, int axis, double theta)
{
    int64_t node = row * p->nx + col, corner;
    double speed = speed_at(p->table, p->ntable, p->table_scale, theta);
    double gx = p->u[node] + speed * cos(theta);
    double gy = p->v[node] + speed * sin(theta);
    double g = sqrt(gx * gx + gy * gy);
    double t = axis == 0 ? p->hy / fabs(gy) : p->hx / fabs(gx);
    double sx, sy, px, py, value = UNREACHABLE, correction = 0.0;
    t = smaller(t, p->reach / g);
    if (!(g > 1e-9))
        t = UNREACHABLE;
    px = p->x[col] + t * gx;
    py = p->y[row] + t * gy;
    if (stencil((px - p->x[0]) / p->hx, (py - p->y[0]) / p->hy, p->nx, p->ny, &corner, &sx, &sy)) {
        value = blend(T, corner, p->nx, sx, sy);
        correction = cone_time(p->cone, px, py)
                     - blend(p->cone_nodes, corner, p->nx, sx, sy);
    }
    return (t * p->cost[node] + correction) + value;
}

/* the new T at node (row, col) from the T of now (hjb._update) */
static double update_node(const Problem *p, const double *T, int64_t row, int64_t col, int axis, double *values)
{
    int64_t node = row * p->nx + col, nh = p->nh, h, best = 0;
    int64_t first = (axis == 0 ? node : col * p->ny + row) * nh;
    const double *tau = p->tau[axis] + first, *sx = p->sx[axis] + first, *sy = p->sy[axis] + first;
    const int64_t *corner = p->corner[axis] + first;
    double f0, f1, f2, curvature, shift = 0.0, refined;
    if (p->fixed[node])
        return T[node];
    for (h = 0; h < nh; h++)  /* independent gathers first, then the first least (NumPy's argmin) */
        values[h] = tau[h] + blend(T, corner[h], p->nx, sx[h], sy[h]);
    f1 = values[0];
    for (h = 1; h < nh; h++) {
        if (values[h] < f1) {
            f1 = values[h];
            best = h;
        }
    }
    f0 = values[(best + nh - 1) % nh];
    f2 = values[(best + 1) % nh];
    curvature = f0 - 2 * f1 + f2;
    if (curvature > 1e-15)
        shift = 0.5 * (f0 - f2) / curvature;
    refined = (double)best * p->step + clip(shift, -1.0, 1.0) * p->step;
    return smaller(T[node], smaller(f1, candidate(p, T, row, col, axis, refined)));
}

/* one line: k-th row (axis 0) or column (axis 1); returns whether any node moved by more than tol */
static int update_line(const Problem *p, double *T, int axis, int64_t k, double tol, int64_t clock,
                       int64_t *changed_row, int64_t *changed_col, double *line, double *values)
{
    int64_t n = axis == 0 ? p->nx : p->ny, m;
    int any = 0;
    for (m = 0; m < n; m++)
        line[m] = axis == 0 ? update_node(p, T, k, m, 0, values) : update_node(p, T, m, k, 1, values);
    for (m = 0; m < n; m++) {
        int64_t node = axis == 0 ? k * p->nx + m : m * p->nx + k;
        double old = T[node];
        if (fabs(line[m] - old) > tol * (1.0 + smaller(old, UNREACHABLE / 2))) {
            any = 1;
            changed_row[axis == 0 ? k : m] = clock;
            changed_col[axis == 0 ? m : k] = clock;
        }
    }
    if (any)
        for (m = 0; m < n; m++)
            T[axis == 0 ? k * p->nx + m : m * p->nx + k] = line[m];
    return any;
}

/* Gauss-Seidel sweeps on T (ny, nx) in place; returns the sweeps done (-1: out of memory) and the
 * last sweep's change [s] in *change (INFINITY while the front still moves). */
int64_t apf_zermelo_sweeps(int64_t nx, int64_t ny, int64_t nh,
                           const double *x, const double *y, const double *u, const double *v, const double *cost,
                           const int64_t *fixed,
                           const double *row_tau, const int64_t *row_corner, const double *row_sx, const double *row_sy,
                           const double *col_tau, const int64_t *col_corner, const double *col_sx, const double *col_sy,
                           const double *table, int64_t ntable, double table_scale,
                           const double *cone, const double *cone_nodes, double hx, double hy, double reach, double step,
                           double tol, double cutoff, int64_t max_sweeps, double *T, double *change)
{
    Problem p;
    int64_t size = nx * ny, longest = nx > ny ? nx : ny, sweeps = 0, clock = 1, i;
    double *before = malloc(sizeof(double) * (size_t)size);
    double *line = malloc(sizeof(double) * (size_t)longest);
    double *values = malloc(sizeof(double) * (size_t)nh);
    int64_t *stamps = malloc(sizeof(int64_t) * (size_t)(2 * (nx + ny)));
    int64_t *changed[2], *updated[2];
    *change = INFINITY;
    if (!before || !line || !values || !stamps) {
        free(before); free(line); free(values); free(stamps);
        return -1;
    }
    p.nx = nx; p.ny = ny; p.nh = nh; p.ntable = ntable;
    p.x = x; p.y = y; p.u = u; p.v = v; p.cost = cost; p.fixed = fixed;
    p.cone = cone; p.cone_nodes = cone_nodes;
    p.tau[0] = row_tau; p.corner[0] = row_corner; p.sx[0] = row_sx; p.sy[0] = row_sy;
    p.tau[1] = col_tau; p.corner[1] = col_corner; p.sx[1] = col_sx; p.sy[1] = col_sy;
    p.table = table; p.table_scale = table_scale; p.hx = hx; p.hy = hy; p.reach = reach; p.step = step;
    changed[0] = stamps; changed[1] = stamps + ny; updated[0] = stamps + ny + nx; updated[1] = stamps + 2 * ny + nx;
    for (i = 0; i < ny + nx; i++) {
        stamps[i] = 1;           /* changed: every line at the start */
        stamps[ny + nx + i] = 0; /* updated: none */
    }
    while (sweeps < max_sweeps) {
        int order;
        int front = 0;
        double largest = 0.0, top = 0.0;
        memcpy(before, T, sizeof(double) * (size_t)size);
        for (order = 0; order < 4; order++) {
            int axis = order / 2;
            int64_t count = axis == 0 ? ny : nx, step_k = order % 2 == 0 ? 1 : -1;
            int64_t k = order % 2 == 0 ? 0 : count - 1;
            for (; k >= 0 && k < count; k += step_k) {
                int64_t lo = k > 0 ? k - 1 : 0, hi = k + 2 < count ? k + 2 : count, newest = changed[axis][lo], j;
                for (j = lo + 1; j < hi; j++)
                    newest = changed[axis][j] > newest ? changed[axis][j] : newest;
                if (newest <= updated[axis][k])
                    continue;
                clock += 1;
                updated[axis][k] = clock;
                update_line(&p, T, axis, k, tol, clock, changed[0], changed[1], line, values);
            }
        }
        sweeps += 1;
        for (i = 0; i < size; i++) {
            if (T[i] < cutoff) {
                double d = fabs(T[i] - before[i]);
                if (before[i] >= cutoff)
                    front = 1;
                largest = d > largest ? d : largest;
                top = T[i] > top ? T[i] : top;
            }
        }
        *change = front ? INFINITY : largest;
        if (*change <= tol * (1.0 + top))
            break;
    }
    free(before); free(line); free(values); free(stamps);
    return sweeps;
}
