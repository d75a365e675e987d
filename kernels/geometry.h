/* Polydisk geometry shared by every stage and by both backends. Everything here uses only
 * IEEE-exact operations (+ - * /, comparisons, floor) with FMA contraction off on both
 * compilers, so the GPU and the host produce bit-identical results; that is why sine and cosine
 * are our own polynomials instead of the (differently rounded) CUDA and libm ones. Both
 * precisions (rsa.h, real) compile from this one source; where the cell-relative positions of
 * the single build need other arithmetic, the difference stays inside the few position helpers
 * below (rsa_delta_*, rsa_*_cell, rsa_length, rsa_radians). */
#ifndef POLYRSA_GEOMETRY_H
#define POLYRSA_GEOMETRY_H

#include "rsa.h"

#define RSA_PI RSA_R(3.14159265358979323846)
#define RSA_TWO_PI RSA_R(6.28318530717958647693)

#if RSA_CELL_RELATIVE
#define RSA_FLOOR floorf
#define RSA_CEIL ceilf
#else
#define RSA_FLOOR floor
#define RSA_CEIL ceil
#endif

/* sin and cos of `angle` (double: |angle| < 1e6; single: |angle| < 100): Cody-Waite reduction
 * by pi/2 into [-pi/4, pi/4], then Taylor series whose truncation error there is below 1e-19
 * (the single build rounds each coefficient; its error stays within a few float ulps). */
RSA_HOSTDEVICE void rsa_sincos(real angle, real *sine, real *cosine)
{
    const real two_over_pi = RSA_R(0.63661977236758134308);
#if RSA_CELL_RELATIVE
    /* pi/2 split so that quadrant * pio2_high is exact in float for |quadrant| < 2^7 */
    const real pio2_high = RSA_R(1.5707855224609375);
    const real pio2_low = RSA_R(1.0804333959057999e-05);
#else
    /* pi/2 split so that quadrant * pio2_high is exact for |quadrant| < 2^20 */
    const real pio2_high = 1.57079632673412561417e+00;
    const real pio2_low = 6.07710050650619224932e-11;
#endif
    real quadrant_real = RSA_FLOOR(angle * two_over_pi + RSA_R(0.5));
    real r = (angle - quadrant_real * pio2_high) - quadrant_real * pio2_low;
    real r2 = r * r;
    real s = RSA_R(1.0 / 355687428096000.0);
    s = s * r2 - RSA_R(1.0 / 1307674368000.0);
    s = s * r2 + RSA_R(1.0 / 6227020800.0);
    s = s * r2 - RSA_R(1.0 / 39916800.0);
    s = s * r2 + RSA_R(1.0 / 362880.0);
    s = s * r2 - RSA_R(1.0 / 5040.0);
    s = s * r2 + RSA_R(1.0 / 120.0);
    s = s * r2 - RSA_R(1.0 / 6.0);
    s = r + r * r2 * s;
    real c = RSA_R(-1.0 / 6402373705728000.0);
    c = c * r2 + RSA_R(1.0 / 20922789888000.0);
    c = c * r2 - RSA_R(1.0 / 87178291200.0);
    c = c * r2 + RSA_R(1.0 / 479001600.0);
    c = c * r2 - RSA_R(1.0 / 3628800.0);
    c = c * r2 + RSA_R(1.0 / 40320.0);
    c = c * r2 - RSA_R(1.0 / 720.0);
    c = c * r2 + RSA_R(1.0 / 24.0);
    c = RSA_R(1.0) - RSA_R(0.5) * r2 + r2 * r2 * c;
    long long quadrant = (long long)quadrant_real;
    switch (((quadrant % 4) + 4) % 4) {
    case 0: *sine = s; *cosine = c; break;
    case 1: *sine = c; *cosine = -s; break;
    case 2: *sine = -s; *cosine = -c; break;
    default: *sine = -c; *cosine = s; break;
    }
}

/* Minimum-image difference along one periodic axis of length `length`, for |delta| < length. */
RSA_HOSTDEVICE real rsa_periodic_delta(real delta, real length)
{
    if (delta > RSA_R(0.5) * length) return delta - length;
    if (delta < RSA_R(-0.5) * length) return delta + length;
    return delta;
}

RSA_HOSTDEVICE real rsa_abs(real v) { return v < RSA_R(0.0) ? -v : v; }

/* The neighbour-grid cell holding point (x, y), with 0 <= x < world_x (clamped against rounding):
 * world coordinates, as the double build keeps them. */
RSA_HOSTDEVICE uint32_t rsa_cell_of(const Params *p, real x, real y)
{
    long long cx = (long long)RSA_FLOOR(x / p->cell_size);
    long long cy = (long long)RSA_FLOOR(y / p->cell_size);
    if (cx < 0) cx = 0;
    if (cy < 0) cy = 0;
    if (cx >= (long long)p->cells_x) cx = p->cells_x - 1;
    if (cy >= (long long)p->cells_y) cy = p->cells_y - 1;
    return (uint32_t)cy * p->cells_x + (uint32_t)cx;
}

/* The k-th (0..8) cell of the 3x3 periodic neighbourhood around `cell`. A world of at least 3x3
 * cells keeps the nine distinct. */
RSA_HOSTDEVICE uint32_t rsa_neighbour_cell(const Params *p, uint32_t cell, int k)
{
    uint32_t cx = cell % p->cells_x;
    uint32_t cy = cell / p->cells_x;
    uint32_t nx = (cx + p->cells_x + (uint32_t)(k % 3) - 1) % p->cells_x;
    uint32_t ny = (cy + p->cells_y + (uint32_t)(k / 3) - 1) % p->cells_y;
    return ny * p->cells_x + nx;
}

/* ---- positions: world coordinates (double build) or cell + fractions (single build) ---- */

/* The neighbour-grid cell a figure lies in. */
RSA_HOSTDEVICE uint32_t rsa_figure_cell(const Params *p, const Figure *f)
{
#if RSA_CELL_RELATIVE
    (void)p;
    return f->cell;
#else
    return rsa_cell_of(p, f->x, f->y);
#endif
}

/* A stored value in its own units: the single build stores fractions of `unit`, the double
 * build the value itself. */
RSA_HOSTDEVICE real rsa_unscaled(real stored, real unit)
{
#if RSA_CELL_RELATIVE
    return stored * unit;
#else
    (void)unit;
    return stored;
#endif
}

/* A stored spatial coordinate or size in length units (fractions of cell_size in the single
 * build), and a stored angle in radians (fractions of angle_range). */
RSA_HOSTDEVICE real rsa_length(const Params *p, real stored)
{
    return rsa_unscaled(stored, p->cell_size);
}

RSA_HOSTDEVICE real rsa_radians(const Params *p, real stored)
{
    return rsa_unscaled(stored, p->angle_range);
}

/* Are distances minimum images (Params.boundary)? A free or walled box has no images: a figure
 * in a cell that the 3x3 neighbourhood wraps around to lies a world away, too far to touch, so
 * the neighbourhood itself needs no change. */
RSA_HOSTDEVICE int rsa_periodic(const Params *p) { return p->boundary == RSA_BOUNDARY_PERIODIC; }

#if RSA_CELL_RELATIVE
/* How many cells `to` lies from `from` along one axis: the minimum image, |steps| <= cells / 2,
 * in a periodic world; the plain difference in a free or walled one. */
RSA_HOSTDEVICE int rsa_cell_steps(const Params *p, uint32_t from, uint32_t to, uint32_t cells)
{
    int steps = (int)to - (int)from;
    if (!rsa_periodic(p)) return steps;
    if (2 * steps > (int)cells) steps -= (int)cells;
    if (2 * steps < -(int)cells) steps += (int)cells;
    return steps;
}
#endif

/* The displacement (dx, dy), in length units, from the point (x, y) to figure f (minimum image in
 * a periodic world),
 * where (x, y) is in the frame of cell `frame` (the double build: world coordinates, and `frame`
 * is ignored; the single build: lengths from that cell's lower corner). */
RSA_HOSTDEVICE void rsa_delta_to(const Params *p, uint32_t frame, real x, real y, const Figure *f,
                                 real *dx, real *dy)
{
#if RSA_CELL_RELATIVE
    int steps_x = rsa_cell_steps(p, frame % p->cells_x, f->cell % p->cells_x, p->cells_x);
    int steps_y = rsa_cell_steps(p, frame / p->cells_x, f->cell / p->cells_x, p->cells_y);
    *dx = ((real)steps_x + f->x) * p->cell_size - x;
    *dy = ((real)steps_y + f->y) * p->cell_size - y;
#else
    (void)frame;
    *dx = f->x - x;
    *dy = f->y - y;
    if (rsa_periodic(p)) {
        *dx = rsa_periodic_delta(*dx, p->world_x);
        *dy = rsa_periodic_delta(*dy, p->world_y);
    }
#endif
}

/* What covers the rounding of the disk windows below: their coordinates are a few ulps off lengths
 * near the enclosing radius, and 2^-10 of it is far above that in both precisions. */
RSA_HOSTDEVICE real rsa_window_slack(const Params *p)
{
    return p->enclosing_radius * RSA_R(1.0 / 1024.0);
}

/* Shapes of more disks than this look at pairs in windows in the overlap test. The windows skip
 * only pairs that cannot touch, so either threshold changes no answer, only the time: a build
 * may set them (POLYRSA_NVRTC_DEFINES, src/backend/nvrtc.rs) to time another on a GPU. */
#ifndef RSA_WINDOW_DISKS
#define RSA_WINDOW_DISKS 8u
#endif

/* ... and in the voxel test (rsa_disk_blocked_at). */
#ifndef RSA_VOXEL_WINDOW_DISKS
#define RSA_VOXEL_WINDOW_DISKS 8u
#endif

/* The first place in x order with x_j > start: the bucket table's guess, then steps. */
RSA_HOSTDEVICE uint32_t rsa_x_order_after(const Params *p, real start)
{
    real bucket = (start - p->disk_x_first) * p->disk_x_buckets_per_length;
    uint32_t k = !(bucket > RSA_R(0.0))              ? p->disk_x_bucket[0]
                 : bucket >= (real)RSA_X_BUCKETS ? p->disk_x_bucket[RSA_X_BUCKETS]
                                                   : p->disk_x_bucket[(uint32_t)bucket];
    /* to the exact place, whatever the table's rounding: x_(k-1) <= start < x_k */
    while (k > 0u && p->disk_x[p->disk_by_x[k - 1u]] > start) --k;
    while (k < p->disk_count && p->disk_x[p->disk_by_x[k]] <= start) ++k;
    return k;
}

/* A figure's disks whose centre (x_j, y_j), in the figure's own frame, lies within `reach` of the
 * point (along, across) there, a pair's condition to touch, pass a window: y_j within reach (the
 * shape's [disk_y_low, disk_y_high] first, for all its disks at once) and x_j within reach, the
 * disks in x order (disk_by_x). Returns the first place in x order with x_j > along - reach, found
 * from the bucket table's guess, or disk_count when the point misses the band; the caller stops at the first
 * x_j >= along + reach. */
RSA_HOSTDEVICE uint32_t rsa_window_start(const Params *p, real along, real across, real reach)
{
    if (across <= p->disk_y_low - reach || across >= p->disk_y_high + reach) return p->disk_count;
    return rsa_x_order_after(p, along - reach);
}

/* Does some disk of a figure pass the window of rsa_window_start? Without the search where the
 * window is wider than the shape's widest gap in x and meets its extent in x: then it holds a
 * disk. The shortcut is exact in exact arithmetic; rounding can only make it say yes where the
 * search says no, so a caller that uses it as a cull (rsa_parent_figures) keeps every answer. */
RSA_HOSTDEVICE int rsa_window_meets(const Params *p, real along, real across, real reach)
{
    if (across <= p->disk_y_low - reach || across >= p->disk_y_high + reach) return 0;
    uint32_t last = p->disk_count - 1u;
    if (RSA_R(2.0) * reach > p->disk_x_gap && along + reach > p->disk_x[p->disk_by_x[0]] &&
        along - reach < p->disk_x[p->disk_by_x[last]])
        return 1;
    /* the band is passed: the search alone */
    uint32_t w = rsa_x_order_after(p, along - reach);
    return w < p->disk_count && p->disk_x[p->disk_by_x[w]] < along + reach;
}

/* Does figure b, displaced by (dx, dy) from figure a (minimum image already applied), overlap a?
 * Two polydisks overlap when some disk of one and some disk of the other have centre distance
 * strictly below the sum of their radii (plus p->overlap_margin, the single build's cover for
 * rounding, rsa.h). The pairs are looked at in windows (rsa_window_start): a's disk i in b's frame
 * is (along, across), and only b's disks within r_i + r_max + margin of it in both coordinates
 * can touch it. */
RSA_HOSTDEVICE int rsa_overlap_at(const Params *p, real angle_a, real dx, real dy, real angle_b)
{
    real reach = RSA_R(2.0) * p->enclosing_radius + p->overlap_margin;
    if (dx * dx + dy * dy >= reach * reach) return 0;
    real sa, ca, sb, cb;
    rsa_sincos(angle_a, &sa, &ca);
    rsa_sincos(angle_b, &sb, &cb);
    /* a few disks' pairs cost less than their windows (callgrind: 2-3% for the dimers) */
    const int windows = p->disk_count > RSA_WINDOW_DISKS;
    real widen = p->disk_r_max + p->overlap_margin + rsa_window_slack(p);
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        real ax = p->disk_x[i] * ca - p->disk_y[i] * sa;
        real ay = p->disk_x[i] * sa + p->disk_y[i] * ca;
        real ox = ax - dx, oy = ay - dy;
        uint32_t first = 0;
        real limit = RSA_R(0.0);
        if (windows) {
            real along = ox * cb + oy * sb;
            first = rsa_window_start(p, along, oy * cb - ox * sb, p->disk_r[i] + widen);
            limit = along + p->disk_r[i] + widen;
        }
        for (uint32_t k = first; k < p->disk_count; ++k) {
            uint32_t j = windows ? p->disk_by_x[k] : k;
            if (windows && p->disk_x[j] >= limit) break;
            real bx = dx + p->disk_x[j] * cb - p->disk_y[j] * sb;
            real by = dy + p->disk_x[j] * sb + p->disk_y[j] * cb;
            real ex = bx - ax;
            real ey = by - ay;
            real contact = p->disk_r[i] + p->disk_r[j] + p->overlap_margin;
            if (ex * ex + ey * ey < contact * contact) return 1;
        }
    }
    return 0;
}

RSA_HOSTDEVICE int rsa_figures_overlap(const Params *p, const Figure *a, const Figure *b)
{
    real dx, dy;
#if RSA_CELL_RELATIVE
    /* in a's cell frame, b relative to a: ((steps + b.x) - a.x) keeps the fractions' bits */
    int steps_x = rsa_cell_steps(p, a->cell % p->cells_x, b->cell % p->cells_x, p->cells_x);
    int steps_y = rsa_cell_steps(p, a->cell / p->cells_x, b->cell / p->cells_x, p->cells_y);
    dx = ((b->x - a->x) + (real)steps_x) * p->cell_size;
    dy = ((b->y - a->y) + (real)steps_y) * p->cell_size;
#else
    rsa_delta_to(p, 0, a->x, a->y, b, &dx, &dy);
#endif
    return rsa_overlap_at(p, rsa_radians(p, a->angle), dx, dy, rsa_radians(p, b->angle));
}

/* ---- the wall (Params.boundary RSA_BOUNDARY_WALL): every disk of a shape inside the box ---- */

/* The distances from the point (x, y), in the frame of cell `frame` (rsa_delta_to), to the box's
 * left, right, lower and upper edges (negative beyond them). The single build's are exact where
 * they matter, near an edge: there the cell's index counted from that edge is small. */
typedef struct EdgeDistances {
    real left, right, low, high;
} EdgeDistances;

RSA_HOSTDEVICE EdgeDistances rsa_edge_distances(const Params *p, uint32_t frame, real x, real y)
{
    EdgeDistances e;
#if RSA_CELL_RELATIVE
    real cx = (real)(frame % p->cells_x), cy = (real)(frame / p->cells_x);
    e.left = cx * p->cell_size + x;
    e.right = ((real)p->cells_x - cx) * p->cell_size - x;
    e.low = cy * p->cell_size + y;
    e.high = ((real)p->cells_y - cy) * p->cell_size - y;
#else
    (void)frame;
    e.left = x;
    e.right = p->world_x - x;
    e.low = y;
    e.high = p->world_y - y;
#endif
    return e;
}

/* How far from every edge a point must be for no shape centred there to reach an edge: every disk
 * lies within R of the centre (the slack covers the rounding of R = |d_i| + r_i). */
RSA_HOSTDEVICE real rsa_wall_reach(const Params *p, real margin)
{
    return p->enclosing_radius + margin + rsa_window_slack(p);
}

/* Wall: does some disk i of figure f come closer to an edge than r_i (+ overlap_margin, the
 * single build's cover for rounding, as in the overlap test)? A disk touching an edge is inside,
 * as two touching disks do not overlap. Stage B rejects such a candidate; 0 for the other
 * boundaries. */
RSA_HOSTDEVICE int rsa_outside_wall(const Params *p, const Figure *f)
{
    if (p->boundary != RSA_BOUNDARY_WALL) return 0;
    EdgeDistances e =
        rsa_edge_distances(p, rsa_figure_cell(p, f), rsa_length(p, f->x), rsa_length(p, f->y));
    real reach = rsa_wall_reach(p, p->overlap_margin);
    if (e.left >= reach && e.right >= reach && e.low >= reach && e.high >= reach) return 0;
    real s, c;
    rsa_sincos(rsa_radians(p, f->angle), &s, &c);
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        real ox = p->disk_x[i] * c - p->disk_y[i] * s;
        real oy = p->disk_x[i] * s + p->disk_y[i] * c;
        real clear = p->disk_r[i] + p->overlap_margin;
        if (e.left + ox < clear || e.right - ox < clear || e.low + oy < clear ||
            e.high - oy < clear)
            return 1;
    }
    return 0;
}

/* Is some angle t0 + 2 pi k inside [low, high]? */
RSA_HOSTDEVICE int rsa_interval_contains(real low, real high, real t0)
{
    real k = RSA_CEIL((low - t0) / RSA_TWO_PI);
    return t0 + k * RSA_TWO_PI <= high;
}

/* A voxel with its size: the lower corner and the sides in x, y (one side) and angle, stored
 * units (rsa.h: the single build's are fractions of its cell and of angle_range). */
typedef struct VoxelBox {
#if RSA_CELL_RELATIVE
    uint32_t cell;
#endif
    real x, y, angle;
    real side, angle_width;
} VoxelBox;

/* The neighbour-grid cell of a voxel (voxels never straddle cells: each starts as one cell). */
RSA_HOSTDEVICE uint32_t rsa_box_cell(const Params *p, const VoxelBox *box)
{
#if RSA_CELL_RELATIVE
    (void)p;
    return box->cell;
#else
    return rsa_cell_of(p, box->x + RSA_R(0.5) * box->side, box->y + RSA_R(0.5) * box->side);
#endif
}

/* Does the box hold a single position (single build: the lattice of rsa_lattice_offset; a
 * shape whose angle never splits looks the same at every angle)? Never in the double build. */
RSA_HOSTDEVICE int rsa_box_finest(const Params *p, const VoxelBox *box)
{
#if RSA_CELL_RELATIVE
    return box->side <= RSA_LATTICE && (!p->split_angle || box->angle_width <= RSA_LATTICE);
#else
    (void)p;
    (void)box;
    return 0;
#endif
}

/* The voxel that a box's corner describes (its size is implied, see Voxel). */
RSA_HOSTDEVICE Voxel rsa_voxel_of(const VoxelBox *box)
{
    Voxel v;
#if RSA_CELL_RELATIVE
    v.cell = box->cell;
#endif
    v.x = box->x;
    v.y = box->y;
    v.angle = box->angle;
    return v;
}

/* Voxel `index` of the initial state: one per cell, cell-sized, covering the whole angle range. */
RSA_HOSTDEVICE Voxel rsa_initial_voxel(const Params *p, uint32_t index)
{
    Voxel v;
#if RSA_CELL_RELATIVE
    (void)p;
    v.cell = index;
    v.x = RSA_R(0.0);
    v.y = RSA_R(0.0);
#else
    v.x = (real)(index % p->cells_x) * p->cell_size;
    v.y = (real)(index / p->cells_x) * p->cell_size;
#endif
    v.angle = RSA_R(0.0);
    return v;
}

/* Children of a split: 8 (halved x, y and angle), or 4 when the angle is never split. */
RSA_HOSTDEVICE uint32_t rsa_children(const Params *p) { return p->split_angle ? 8u : 4u; }

/* Voxel `index` of the array: the first p->fine_voxels have the fine size, the rest twice it
 * (in the angle too when splits halve it). */
RSA_HOSTDEVICE VoxelBox rsa_voxel_box(const Params *p, const Voxel *voxels, uint32_t index)
{
    VoxelBox box;
    real scale = index < p->fine_voxels ? RSA_R(1.0) : RSA_R(2.0);
#if RSA_CELL_RELATIVE
    box.cell = voxels[index].cell;
#endif
    box.x = voxels[index].x;
    box.y = voxels[index].y;
    box.angle = voxels[index].angle;
    box.side = scale * p->voxel_side;
    box.angle_width = (p->split_angle ? scale : RSA_R(1.0)) * p->voxel_angle;
    return box;
}

/* Child k (0 .. rsa_children - 1) of a split: halved in x (bit 0), y (bit 1) and, when splits
 * halve it, angle (bit 2). Children keep their parent's place in the order, so the order (and
 * the random stream) is the same whether a pipeline splits and squashes in two passes or tests
 * the children before writing them. */
RSA_HOSTDEVICE VoxelBox rsa_voxel_child(const Params *p, VoxelBox parent, uint32_t k)
{
    VoxelBox child;
#if RSA_CELL_RELATIVE
    child.cell = parent.cell;
#endif
    child.side = RSA_R(0.5) * parent.side;
    child.angle_width = p->split_angle ? RSA_R(0.5) * parent.angle_width : parent.angle_width;
    child.x = parent.x + ((k & 1u) ? child.side : RSA_R(0.0));
    child.y = parent.y + ((k & 2u) ? child.side : RSA_R(0.0));
    child.angle = parent.angle + ((k & 4u) ? child.angle_width : RSA_R(0.0));
    return child;
}

/* For every disk of a shape whose centre lies anywhere in `box` (all x, y, angle inside it),
 * the axis-aligned box that holds that disk's centre: the exact interval bounds of cos and sin
 * over the voxel's angle interval (thesis 2.2.4, with its y-term typo corrected). In length units,
 * in the voxel's frame (rsa_delta_to). */
typedef struct DiskRange {
    real x_low, x_high, y_low, y_high;
} DiskRange;

/* The bounds of cos and sin over the angle interval [low, low + width] (radians). */
typedef struct AngleBounds {
    real cos_min, cos_max, sin_min, sin_max;
} AngleBounds;

RSA_HOSTDEVICE AngleBounds rsa_angle_bounds(real low, real width)
{
    real high = low + width;
    real s_low, c_low, s_high, c_high;
    rsa_sincos(low, &s_low, &c_low);
    rsa_sincos(high, &s_high, &c_high);
    const real one = RSA_R(1.0), half_pi = RSA_R(0.5) * RSA_PI;
    AngleBounds b;
    b.cos_max = rsa_interval_contains(low, high, RSA_R(0.0)) ? one : (c_low > c_high ? c_low : c_high);
    b.cos_min = rsa_interval_contains(low, high, RSA_PI) ? -one : (c_low < c_high ? c_low : c_high);
    b.sin_max = rsa_interval_contains(low, high, half_pi) ? one : (s_low > s_high ? s_low : s_high);
    b.sin_min = rsa_interval_contains(low, high, -half_pi) ? -one : (s_low < s_high ? s_low : s_high);
    return b;
}

/* Disk `disk`'s range box less the voxel's corner and side: d times the bounds of cos and sin.
 * The same for every voxel of one angle interval (a split's children of one angle half). */
RSA_HOSTDEVICE DiskRange rsa_disk_offset(const Params *p, const AngleBounds *b, uint32_t disk)
{
    real d = p->disk_distance[disk];
    DiskRange offset;
    offset.x_low = d * b->cos_min;
    offset.x_high = d * b->cos_max;
    offset.y_low = d * b->sin_min;
    offset.y_high = d * b->sin_max;
    return offset;
}

/* The range box in `box` of the disk with that offset. */
RSA_HOSTDEVICE DiskRange rsa_range_at(const Params *p, const VoxelBox *box, const DiskRange *offset)
{
    real x = rsa_length(p, box->x), y = rsa_length(p, box->y), side = rsa_length(p, box->side);
    DiskRange range;
    range.x_low = x + offset->x_low;
    range.x_high = x + side + offset->x_high;
    range.y_low = y + offset->y_low;
    range.y_high = y + side + offset->y_high;
    return range;
}

/* Does disk i start a run of equal directions from the centre? Disks of one run share their
 * angle bounds (a chain's are all at 0 or pi): loops over the disks in order compute the bounds
 * only where a run starts (the same bounds from the same inputs). */
RSA_HOSTDEVICE int rsa_direction_changes(const Params *p, uint32_t i)
{
    return i == 0 || p->disk_direction[i] != p->disk_direction[i - 1];
}

/* Every disk's offset for the angle interval of `box` (rsa_disk_offset). */
RSA_HOSTDEVICE void rsa_disk_offsets(const Params *p, const VoxelBox *box, DiskRange *offsets)
{
    AngleBounds bounds;
    real width = rsa_radians(p, box->angle_width), start = rsa_radians(p, box->angle);
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        if (rsa_direction_changes(p, i))
            bounds = rsa_angle_bounds(start + p->disk_direction[i], width);
        offsets[i] = rsa_disk_offset(p, &bounds, i);
    }
}

/* Wall: does every shape in the box bring some disk i closer to an edge than r_i (+ voxel_margin,
 * rsa.h)? True when one disk's range box (rsa_range_at) lies that close to one edge everywhere,
 * so that the farthest the disk gets from that edge over the whole box is within its radius: no
 * position in the box can ever be filled. (A bound reached exactly removes the box: what it loses
 * is the edge of the allowed region, of measure zero, while keeping it would split along the edge
 * for ever where the edge falls on voxel sides, e.g. disks of radius 1/2 in cells of 1.) The
 * single build's finest box is its corner, decided as stage B decides it (rsa_voxel_rejected).
 * Always 0 for the other boundaries. */
RSA_HOSTDEVICE int rsa_box_outside_wall(const Params *p, const VoxelBox *box)
{
    if (p->boundary != RSA_BOUNDARY_WALL) return 0;
#if RSA_CELL_RELATIVE
    if (rsa_box_finest(p, box)) {
        Figure corner;
        corner.cell = box->cell;
        corner.x = box->x;
        corner.y = box->y;
        corner.angle = box->angle;
        return rsa_outside_wall(p, &corner);
    }
#endif
    real side = rsa_length(p, box->side);
    EdgeDistances e = rsa_edge_distances(p, rsa_box_cell(p, box), rsa_length(p, box->x),
                                         rsa_length(p, box->y));
    /* the box's nearest points to the far edges are its far sides */
    real reach = rsa_wall_reach(p, p->voxel_margin);
    if (e.left >= reach && e.right - side >= reach && e.low >= reach && e.high - side >= reach)
        return 0;
    AngleBounds b;
    real width = rsa_radians(p, box->angle_width), start = rsa_radians(p, box->angle);
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        if (rsa_direction_changes(p, i)) b = rsa_angle_bounds(start + p->disk_direction[i], width);
        DiskRange o = rsa_disk_offset(p, &b, i);
        real clear = p->disk_r[i] + p->voxel_margin;
        if (e.left + side + o.x_high <= clear || e.right - o.x_low <= clear ||
            e.low + side + o.y_high <= clear || e.high - o.y_low <= clear)
            return 1;
    }
    return 0;
}

/* What stage E's single-figure test needs of the virtual shape in one voxel: every disk's range
 * box, and which disks can take part in blocking it. The farthest point of a disk's range box
 * from any point is at least the box's half-diagonal, so a disk whose half-diagonal reaches
 * r_i + r_max can block nothing; early, large voxels have none, and skip the neighbour scan. */
typedef struct VoxelDisks {
    DiskRange range[RSA_LOCAL_DISKS];
    uint32_t usable[RSA_LOCAL_DISKS];
    uint32_t usable_count;
    real reach; /* rsa_voxel_reach */
} VoxelDisks;

/* r_max + voxel_margin + what covers the rounding of the windows of rsa_disk_blocked_at: the
 * reach of a virtual disk's window, less its radius. */
RSA_HOSTDEVICE real rsa_voxel_reach(const Params *p)
{
    return p->disk_r_max + p->voxel_margin + rsa_window_slack(p);
}

/* Can disk i, with this range box, take part in blocking a voxel (VoxelDisks)? */
RSA_HOSTDEVICE int rsa_disk_usable(const Params *p, const DiskRange *r, uint32_t i)
{
    real half_x = RSA_R(0.5) * (r->x_high - r->x_low);
    real half_y = RSA_R(0.5) * (r->y_high - r->y_low);
    real reach = p->disk_r[i] + p->disk_r_max + p->voxel_margin;
    return half_x * half_x + half_y * half_y < reach * reach;
}

/* The usable disks of out->range (VoxelDisks). */
RSA_HOSTDEVICE void rsa_voxel_usable(const Params *p, VoxelDisks *out)
{
    uint32_t count = 0;
    for (uint32_t i = 0; i < p->disk_count; ++i)
        if (rsa_disk_usable(p, &out->range[i], i)) out->usable[count++] = i;
    out->usable_count = count;
    out->reach = rsa_voxel_reach(p);
}

/* VoxelDisks of a box whose angle interval's offsets are known (rsa_disk_offsets). */
RSA_HOSTDEVICE void rsa_voxel_disks_at(const Params *p, const VoxelBox *box,
                                       const DiskRange *offsets, VoxelDisks *out)
{
    for (uint32_t i = 0; i < p->disk_count; ++i) out->range[i] = rsa_range_at(p, box, &offsets[i]);
    rsa_voxel_usable(p, out);
}

/* The box's own offsets are computed into the range boxes' place, each then turned into its box. */
RSA_HOSTDEVICE void rsa_voxel_disks(const Params *p, const VoxelBox *box, VoxelDisks *out)
{
    rsa_disk_offsets(p, box, out->range);
    rsa_voxel_disks_at(p, box, out->range, out);
}

/* Does disk j of the placed figure (at (fx, fy) in the voxel's frame, its angle's sine and cosine
 * sf, cf) overlap disk i of every shape that could be placed in the voxel: is the largest distance
 * from its centre to disk i's range box below r_i + r_j (+ p->voxel_margin)? */
RSA_HOSTDEVICE int rsa_disk_pair_blocks(const Params *p, const DiskRange *range, uint32_t i,
                                        uint32_t j, real fx, real fy, real sf, real cf)
{
    real px = fx + p->disk_x[j] * cf - p->disk_y[j] * sf;
    real py = fy + p->disk_x[j] * sf + p->disk_y[j] * cf;
    real ax = px - range->x_low;
    real bx = range->x_high - px;
    real ay = py - range->y_low;
    real by = range->y_high - py;
    real far_x = ax > bx ? ax : bx;
    real far_y = ay > by ? ay : by;
    real contact = p->disk_r[i] + p->disk_r[j] + p->voxel_margin;
    return far_x * far_x + far_y * far_y < contact * contact;
}

/* Does disk j of the figure, for some j in disk i's window, block the voxel (rsa_disk_pair_blocks)?
 * `reach` is rsa_voxel_reach. */
RSA_HOSTDEVICE int rsa_disk_blocked_at(const Params *p, const DiskRange *range, uint32_t i,
                                       real reach, real fx, real fy, real sf, real cf)
{
    /* up to RSA_VOXEL_WINDOW_DISKS disks, every pair costs less time than the window, though
     * more instructions (CPU emulation, 2 cores, bench shapes: config7's 3 disks 17% and
     * config3's 4 12% less time, config6's 6 4%, with 2-34% more instructions under callgrind:
     * likely the branches of the window's search; results/shapes/
     * 2026-12-24-cpu-voxel-window-8) */
    if (p->disk_count <= RSA_VOXEL_WINDOW_DISKS) {
        for (uint32_t j = 0; j < p->disk_count; ++j)
            if (rsa_disk_pair_blocks(p, range, i, j, fx, fy, sf, cf)) return 1;
        return 0;
    }
    real cx = RSA_R(0.5) * (range->x_low + range->x_high) - fx;
    real cy = RSA_R(0.5) * (range->y_low + range->y_high) - fy;
    real along = cx * cf + cy * sf; /* c_i in the figure's frame */
    real across = cy * cf - cx * sf;
    real disk_reach = p->disk_r[i] + reach;
    real limit = along + disk_reach;
    for (uint32_t k = rsa_window_start(p, along, across, disk_reach); k < p->disk_count; ++k) {
        uint32_t j = p->disk_by_x[k];
        if (p->disk_x[j] >= limit) break;
        if (rsa_disk_pair_blocks(p, range, i, j, fx, fy, sf, cf)) return 1;
    }
    return 0;
}

/* Does the placed figure, at (fx, fy) relative to the voxel's own frame (minimum image applied,
 * voxel corner at its true coordinates; rsa_figure_near_voxel), sf and cf the sine and cosine of
 * its angle, overlap every shape that could be placed in the voxel? True when, for some disk i
 * of the virtual shape and disk j of the figure, the largest distance between their centres over
 * the whole voxel is below r_i + r_j (+ p->voxel_margin, rsa.h). Only the usable virtual disks
 * (rsa_voxel_disks) in `allowed` (bit i: disk i) are tried: the caller passes all disks, or
 * leaves out only disks that cannot block (a split's children, rsa_parent_figures in stages.h).
 * Returns 1 + the first virtual disk found to block, or 0.
 *
 * Which pairs can block: the largest distance from disk j's centre f_j to disk i's range box is
 * at least its distance to the box's centre c_i, and |c_i - f_j| is at least the difference of
 * either coordinate in the figure's own frame, (u, v) for c_i and (x_j, y_j) for f_j. So a pair
 * blocks only if |u - x_j| and |v - y_j| are both below r_i + r_max + margin: a virtual disk whose
 * v is that far outside the figure's [disk_y_low, disk_y_high] meets none of its disks, and the others only
 * the disks in a window of x (disk_by_x, rsa_window_start). A thin shape's figure is a band
 * that most virtual disks miss, and each disk of a chain meets two or three of another's. The
 * windows only skip pairs that cannot block, so the answer is the one every pair would give. */
RSA_HOSTDEVICE uint32_t rsa_voxel_blocked_at(const Params *p, const VoxelDisks *disks, real fx,
                                             real fy, real sf, real cf, uint64_t allowed)
{
    for (uint32_t u = 0; u < disks->usable_count; ++u) {
        uint32_t i = disks->usable[u];
        if (!((allowed >> i) & 1u)) continue;
        if (rsa_disk_blocked_at(p, &disks->range[i], i, disks->reach, fx, fy, sf, cf)) return i + 1u;
    }
    return 0;
}

/* rsa_voxel_blocked_at with every disk, for a figure. */
RSA_HOSTDEVICE int rsa_voxel_blocked_by(const Params *p, const VoxelDisks *disks, real fx, real fy,
                                        const Figure *figure)
{
    real sf, cf;
    rsa_sincos(rsa_radians(p, figure->angle), &sf, &cf);
    return rsa_voxel_blocked_at(p, disks, fx, fy, sf, cf, ~(uint64_t)0);
}

/* Where a figure sits in the voxel's frame: the minimum image of its centre relative to the
 * voxel's centre, shifted back to the voxel's frame (world coordinates around the voxel, or
 * lengths from its cell's corner). Returns 0 when the figure is too far to block the voxel (the
 * virtual shape at the voxel's centre must overlap it, so the centres are closer than 2R). */
RSA_HOSTDEVICE int rsa_figure_near_voxel(const Params *p, const VoxelBox *box, const Figure *figure,
                                         real *fx, real *fy)
{
    real centre_x = rsa_length(p, box->x) + RSA_R(0.5) * rsa_length(p, box->side);
    real centre_y = rsa_length(p, box->y) + RSA_R(0.5) * rsa_length(p, box->side);
    real dx, dy;
    rsa_delta_to(p, rsa_box_cell(p, box), centre_x, centre_y, figure, &dx, &dy);
    real reach = RSA_R(2.0) * p->enclosing_radius + p->voxel_margin;
    if (dx * dx + dy * dy >= reach * reach) return 0;
    *fx = centre_x + dx;
    *fy = centre_y + dy;
    return 1;
}

#endif
