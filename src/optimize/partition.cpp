// The three levels of the Analyst's partition, on summed-area tables of cost and squared cost.
#include "optimize/partition.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <queue>
#include <unordered_map>
#include <utility>

namespace yafrid {
namespace {

// Partition Private Helpers

// Summed-area tables of the map's cost (and optionally squared cost), so that a zone's cost and
// spread are O(1). Built here because the map is const and may have no table of its own.
class CostTable {
  public:
    CostTable(const ImportanceMap& map, bool with_squares)
        : width_(map.width()), height_(map.height()) {
        size_t stride = size_t(width_) + 1;
        sum_.assign(stride * (size_t(height_) + 1), 0.0);
        if (with_squares) sq_.assign(sum_.size(), 0.0);
        for (int y = 0; y < height_; ++y) {
            double row = 0, row_sq = 0;
            size_t above = size_t(y) * stride, here = size_t(y + 1) * stride;
            for (int x = 0; x < width_; ++x) {
                double c = map.at(x, y);
                row += c;
                sum_[here + x + 1] = sum_[above + x + 1] + row;
                if (with_squares) {
                    row_sq += c * c;
                    sq_[here + x + 1] = sq_[above + x + 1] + row_sq;
                }
            }
        }
    }

    int width() const { return width_; }
    int height() const { return height_; }
    double sum(const Region& r) const { return rect(sum_, r); }
    double sum_squares(const Region& r) const { return rect(sq_, r); }

    // Standard deviation of the per-pixel cost over its mean; 0 for a zero-cost region.
    double spread(const Region& r) const {
        double n = double(r.area());
        if (n <= 0) return 0;
        double mean = sum(r) / n;
        double var = std::max(0.0, sum_squares(r) / n - mean * mean);
        if (mean <= 0) return var > 0 ? std::numeric_limits<double>::infinity() : 0.0;
        return std::sqrt(var) / mean;
    }

    Zone zone(const Region& r) const {
        double cost = sum(r);
        return Zone{r, cost, r.empty() ? 0.0 : cost / double(r.area())};
    }

  private:
    double rect(const std::vector<double>& t, const Region& r) const {
        size_t stride = size_t(width_) + 1;
        auto at = [&](int x, int y) { return t[size_t(y) * stride + size_t(x)]; };
        return at(r.x1, r.y1) - at(r.x0, r.y1) - at(r.x1, r.y0) + at(r.x0, r.y0);
    }

    int width_, height_;
    std::vector<double> sum_, sq_;
};

struct MinSize {
    int width, height;
};

MinSize min_size(const ImportanceMap& map, const PartitionOptions& o) {
    return {o.min_width > 0 ? o.min_width : std::max(1, map.width() / 6),
            o.min_height > 0 ? o.min_height : std::max(1, map.height() / 4)};
}

bool before(const Region& a, const Region& b) { return a.y0 != b.y0 ? a.y0 < b.y0 : a.x0 < b.x0; }

void sort_zones(std::vector<Zone>& zones) {
    std::sort(zones.begin(), zones.end(),
              [](const Zone& a, const Zone& b) { return before(a.region, b.region); });
}

// Level 1

void split_level1(const CostTable& t, const Region& r, MinSize min, double max_spread,
                  std::vector<Zone>& out) {
    bool can_x = r.width() >= 2 * min.width, can_y = r.height() >= 2 * min.height;
    if ((!can_x && !can_y) || !(t.spread(r) > max_spread)) {
        out.push_back(t.zone(r));
        return;
    }
    int mx = can_x ? r.x0 + r.width() / 2 : r.x1;
    int my = can_y ? r.y0 + r.height() / 2 : r.y1;
    split_level1(t, Region{r.x0, r.y0, mx, my}, min, max_spread, out);
    if (can_x) split_level1(t, Region{mx, r.y0, r.x1, my}, min, max_spread, out);
    if (can_y) split_level1(t, Region{r.x0, my, mx, r.y1}, min, max_spread, out);
    if (can_x && can_y) split_level1(t, Region{mx, my, r.x1, r.y1}, min, max_spread, out);
}

std::vector<Zone> level1(const CostTable& t, const ImportanceMap& map, const PartitionOptions& o) {
    std::vector<Zone> out;
    if (map.width() <= 0 || map.height() <= 0) return out;
    split_level1(t, Region{0, 0, map.width(), map.height()}, min_size(map, o),
                 o.max_complexity_spread, out);
    sort_zones(out);
    return out;
}

// Level 2

// A zone being joined, with the range of complexities of the level-1 zones it is made of, so
// that a chain of small steps cannot join zones that differ by more than the tolerance.
struct JoinZone {
    Region region;
    double lo, hi;
    bool alive = true;
};

bool similar(double lo, double hi, double tolerance) {
    double diff = hi - lo;
    return diff <= 0 || diff < tolerance * std::max(std::abs(lo), std::abs(hi));
}

std::vector<Zone> level2(const CostTable& t, std::vector<Zone> zones, const PartitionOptions& o) {
    sort_zones(zones);
    std::vector<JoinZone> work;
    work.reserve(zones.size());
    for (const Zone& z : zones) {
        double c = t.zone(z.region).complexity;
        work.push_back(JoinZone{z.region, c, c});
    }
    // Zones are disjoint, so a top-left corner names at most one of them.
    auto key = [&](int x, int y) { return (long long)y * (t.width() + 1) + x; };
    std::unordered_map<long long, size_t> by_corner;
    by_corner.reserve(work.size() * 2);
    for (size_t i = 0; i < work.size(); ++i)
        by_corner[key(work[i].region.x0, work[i].region.y0)] = i;
    auto find = [&](int x, int y) -> JoinZone* {
        auto it = by_corner.find(key(x, y));
        return it == by_corner.end() ? nullptr : &work[it->second];
    };

    for (bool changed = true; changed;) {
        changed = false;
        for (JoinZone& a : work) {
            if (!a.alive) continue;
            for (;;) {
                const Region& r = a.region;
                JoinZone* right = find(r.x1, r.y0);
                if (right && right->region.y1 != r.y1) right = nullptr;
                JoinZone* below = find(r.x0, r.y1);
                if (below && below->region.x1 != r.x1) below = nullptr;
                // Of the two candidates, join the one that keeps the complexity range narrower.
                JoinZone* best = nullptr;
                double best_range = 0;
                for (JoinZone* b : {right, below}) {
                    if (!b) continue;
                    double lo = std::min(a.lo, b->lo), hi = std::max(a.hi, b->hi);
                    if (!similar(lo, hi, o.join_tolerance)) continue;
                    if (!best || hi - lo < best_range) best = b, best_range = hi - lo;
                }
                if (!best) break;
                a.region = Region{r.x0, r.y0, std::max(r.x1, best->region.x1),
                                  std::max(r.y1, best->region.y1)};
                a.lo = std::min(a.lo, best->lo);
                a.hi = std::max(a.hi, best->hi);
                best->alive = false;
                by_corner.erase(key(best->region.x0, best->region.y0));
                changed = true;
            }
        }
    }
    std::vector<Zone> out;
    for (const JoinZone& z : work)
        if (z.alive) out.push_back(t.zone(z.region));
    sort_zones(out);
    return out;
}

// Level 3

// The cut of `r` along x (or y) in [x0 + half, x1 - half] that comes closest to halving its cost.
std::optional<int> median_cut(const CostTable& t, const Region& r, bool along_x, int half) {
    int a = along_x ? r.x0 : r.y0, b = along_x ? r.x1 : r.y1;
    int lo = a + half, hi = b - half;
    if (hi < lo) return std::nullopt;
    auto left_cost = [&](int c) {
        return t.sum(along_x ? Region{r.x0, r.y0, c, r.y1} : Region{r.x0, r.y0, r.x1, c});
    };
    double goal = t.sum(r) / 2;
    if (!(goal > 0)) return std::clamp(a + (b - a) / 2, lo, hi);
    // The left cost grows with the cut (costs are not negative): first cut reaching the goal.
    int first = lo, last = hi;
    while (first < last) {
        int mid = first + (last - first) / 2;
        if (left_cost(mid) >= goal)
            last = mid;
        else
            first = mid + 1;
    }
    int cut = first;
    if (cut > lo && std::abs(left_cost(cut - 1) - goal) <= std::abs(left_cost(cut) - goal)) --cut;
    return cut;
}

// Splits `r` along its longer side (the other one if the longer cannot be cut) at the median.
std::optional<std::pair<Region, Region>> split_at_median(const CostTable& t, const Region& r,
                                                         MinSize half) {
    bool x_first = r.width() >= r.height();
    for (bool along_x : {x_first, !x_first}) {
        auto cut = median_cut(t, r, along_x, along_x ? half.width : half.height);
        if (!cut) continue;
        if (along_x)
            return std::pair{Region{r.x0, r.y0, *cut, r.y1}, Region{*cut, r.y0, r.x1, r.y1}};
        return std::pair{Region{r.x0, r.y0, r.x1, *cut}, Region{r.x0, *cut, r.x1, r.y1}};
    }
    return std::nullopt;
}

std::vector<Zone> level3(const CostTable& t, const ImportanceMap& map, std::vector<Zone> zones,
                         const PartitionOptions& o) {
    if (zones.empty()) return zones;
    for (Zone& z : zones) z = t.zone(z.region);
    double total = 0;
    for (const Zone& z : zones) total += z.cost;

    bool balance = o.target_tasks <= 0;
    size_t target = size_t(std::max(o.target_tasks, 0));
    if (balance) {
        // The prototype's rule: halve zones at the mean cost, quarter those at 1.5x.
        double mean = total / double(zones.size());
        for (const Zone& z : zones) target += z.cost >= 1.5 * mean ? 4 : z.cost >= mean ? 2 : 1;
        target = std::max(target, size_t(std::max(o.min_tasks, 0)));
    }
    size_t cap = balance ? std::max(target, zones.size()) * 16 : target;

    MinSize min = min_size(map, o);
    MinSize half{std::max(1, min.width / 2), std::max(1, min.height / 2)};
    auto cheaper = [](const Zone& a, const Zone& b) {
        if (a.cost != b.cost) return a.cost < b.cost;
        return before(b.region, a.region);  // among equals the first in order comes out first
    };
    std::priority_queue<Zone, std::vector<Zone>, decltype(cheaper)> heap(cheaper, zones);
    std::vector<Zone> done;  // zones that cannot be split further
    auto count = [&] { return heap.size() + done.size(); };
    while (!heap.empty() && count() < cap) {
        const Zone top = heap.top();
        bool over = balance && top.cost > o.max_imbalance * total / double(count());
        if (count() >= target && !over) break;
        heap.pop();
        auto halves = split_at_median(t, top.region, half);
        if (!halves) {
            done.push_back(top);
            // The costliest zone cannot shrink, so more splits would only raise the imbalance.
            if (count() >= target) break;
            continue;
        }
        heap.push(t.zone(halves->first));
        heap.push(t.zone(halves->second));
    }
    std::vector<Zone> out = std::move(done);
    for (; !heap.empty(); heap.pop()) out.push_back(heap.top());
    sort_zones(out);
    return out;
}

}  // namespace

// Partition Public Functions

std::vector<Zone> partition_level1(const ImportanceMap& map, const PartitionOptions& options) {
    return level1(CostTable(map, true), map, options);
}

std::vector<Zone> partition_level2(const ImportanceMap& map, std::vector<Zone> zones,
                                   const PartitionOptions& options) {
    return level2(CostTable(map, false), std::move(zones), options);
}

std::vector<Zone> partition_level3(const ImportanceMap& map, std::vector<Zone> zones,
                                   const PartitionOptions& options) {
    return level3(CostTable(map, false), map, std::move(zones), options);
}

std::vector<Zone> partition(const ImportanceMap& map, const PartitionOptions& options, int levels) {
    if (map.width() <= 0 || map.height() <= 0) return {};
    CostTable t(map, levels >= 1);
    if (levels <= 0) return {t.zone(Region{0, 0, map.width(), map.height()})};
    std::vector<Zone> zones = level1(t, map, options);
    if (levels >= 2) zones = level2(t, std::move(zones), options);
    if (levels >= 3) zones = level3(t, map, std::move(zones), options);
    return zones;
}

std::vector<Piece> split_for_agents(const ImportanceMap& map, const std::vector<Region>& zones,
                                    size_t target, int min_side) {
    CostTable t(map, false);
    std::vector<Piece> pieces;
    pieces.reserve(std::max(target, zones.size()));
    for (size_t i = 0; i < zones.size(); ++i) pieces.push_back(Piece{zones[i], t.sum(zones[i]), i});
    if (target <= pieces.size()) return pieces;
    const MinSize half{std::max(1, min_side), std::max(1, min_side)};
    auto cheaper = [&](size_t a, size_t b) {
        if (pieces[a].cost != pieces[b].cost) return pieces[a].cost < pieces[b].cost;
        return a > b;  // among equals the first made comes out first
    };
    std::priority_queue<size_t, std::vector<size_t>, decltype(cheaper)> heap(cheaper);
    for (size_t i = 0; i < pieces.size(); ++i) heap.push(i);
    while (!heap.empty() && pieces.size() < target) {
        const size_t top = heap.top();
        heap.pop();
        auto halves = split_at_median(t, pieces[top].region, half);
        if (!halves) continue;  // as small as a piece may be: it stays whole
        const size_t zone = pieces[top].zone;
        pieces[top] = Piece{halves->first, t.sum(halves->first), zone};
        pieces.push_back(Piece{halves->second, t.sum(halves->second), zone});
        heap.push(top);
        heap.push(pieces.size() - 1);
    }
    std::sort(pieces.begin(), pieces.end(), [](const Piece& a, const Piece& b) {
        if (a.zone != b.zone) return a.zone < b.zone;
        return before(a.region, b.region);
    });
    return pieces;
}

Image draw_partition(const ImportanceMap& map, const std::vector<Zone>& zones) {
    Image image(map.width(), map.height());
    float peak = 0;
    for (float c : map.costs()) peak = std::max(peak, c);
    for (int y = 0; y < map.height(); ++y) {
        for (int x = 0; x < map.width(); ++x) {
            float v = peak > 0 ? std::sqrt(std::max(0.0f, map.at(x, y)) / peak) : 0.0f;
            image.at(x, y) = Rgb(v);
        }
    }
    const Rgb border(1.0f, 0.45f, 0.0f);
    for (const Zone& z : zones) {
        Region r{std::max(z.region.x0, 0), std::max(z.region.y0, 0),
                 std::min(z.region.x1, map.width()), std::min(z.region.y1, map.height())};
        if (r.empty()) continue;
        for (int x = r.x0; x < r.x1; ++x) image.at(x, r.y0) = image.at(x, r.y1 - 1) = border;
        for (int y = r.y0; y < r.y1; ++y) image.at(r.x0, y) = image.at(r.x1 - 1, y) = border;
    }
    return image;
}

double cost_imbalance(const std::vector<Zone>& zones) {
    if (zones.empty()) return 1.0;
    double total = 0, peak = 0;
    for (const Zone& z : zones) total += z.cost, peak = std::max(peak, z.cost);
    double mean = total / double(zones.size());
    return mean > 0 ? peak / mean : 1.0;
}

}  // namespace yafrid
