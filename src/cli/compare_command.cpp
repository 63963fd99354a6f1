// `yafrid compare A.exr B.exr`: are two renders the same? Prints the largest difference, PSNR and
// the relMSE of A with B as the reference (the benchmarks' error measure); with --worst N, the N
// pixels that make most of it (where a render's fireflies are).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "cli/commands.h"
#include "core/image.h"

namespace yafrid::cli {

void add_compare_command(CLI::App& app) {
    auto a = std::make_shared<std::string>();
    auto b = std::make_shared<std::string>();
    auto tolerance = std::make_shared<double>(0.0);
    auto worst = std::make_shared<int>(0);
    CLI::App* cmd = app.add_subcommand("compare", "Compare two EXR images pixel by pixel");
    cmd->add_option("a", *a, "First EXR")->required();
    cmd->add_option("b", *b, "Second EXR")->required();
    cmd->add_option("--tolerance", *tolerance, "Largest absolute difference still counted equal");
    cmd->add_option("--worst", *worst,
                    "Also list the N pixels with the largest share of the relMSE")
        ->check(CLI::Range(0, 1000));
    cmd->callback([a, b, tolerance, worst] {
        auto ia = read_exr(*a);
        auto ib = read_exr(*b);
        if (!ia.ok() || !ib.ok()) {
            fmt::print(stderr, "yafrid compare: error: {}\n", (!ia.ok() ? ia : ib).error().message);
            return set_exit_code(2);
        }
        if (ia->width() != ib->width() || ia->height() != ib->height()) {
            fmt::print("different sizes: {}x{} and {}x{}\n", ia->width(), ia->height(), ib->width(),
                       ib->height());
            return set_exit_code(1);
        }
        double max_diff = 0, se = 0, rel_se = 0, sum_a = 0, sum_b = 0;
        long long differing = 0;
        std::vector<std::pair<double, size_t>> per_pixel;  // (relative squared error, index)
        if (*worst > 0) per_pixel.reserve(ia->pixels().size());
        for (size_t i = 0; i < ia->pixels().size(); ++i) {
            const Rgb &p = ia->pixels()[i], &q = ib->pixels()[i];
            bool same = true;
            double pixel_rel_se = 0;
            for (int c = 0; c < 3; ++c) {
                double d = std::abs(double(p[c]) - double(q[c]));
                if (p[c] != q[c]) same = false;
                max_diff = std::max(max_diff, d);
                se += d * d;
                pixel_rel_se += d * d / (double(q[c]) * double(q[c]) + kRelMseFloor);
                sum_a += p[c];
                sum_b += q[c];
            }
            rel_se += pixel_rel_se;
            if (*worst > 0) per_pixel.emplace_back(pixel_rel_se, i);
            if (!same) ++differing;
        }
        double mse = se / (3.0 * double(ia->pixels().size()));
        if (differing == 0) {
            fmt::print("identical ({}x{}, bit for bit)\n", ia->width(), ia->height());
            return set_exit_code(0);
        }
        double psnr = mse > 0 ? 10 * std::log10(1.0 / mse) : INFINITY;
        // relMSE: squared error over (reference^2 + kRelMseFloor), per channel, averaged.
        double rel_mse = rel_se / (3.0 * double(ia->pixels().size()));
        fmt::print(
            "{} of {} pixels differ; max abs difference {:.6g}; PSNR {:.2f} dB; relMSE {:.6g}; "
            "mean A/B {:.5f}\n",
            differing, ia->pixels().size(), max_diff, psnr, rel_mse,
            sum_b > 0 ? sum_a / sum_b : 0.0);
        const size_t n = std::min(per_pixel.size(), size_t(*worst));
        std::partial_sort(per_pixel.begin(), per_pixel.begin() + std::ptrdiff_t(n), per_pixel.end(),
                          [](const auto& x, const auto& y) {
                              return x.first > y.first ||
                                     (x.first == y.first && x.second < y.second);
                          });
        for (size_t k = 0; k < n; ++k) {
            const size_t i = per_pixel[k].second;
            const Rgb &p = ia->pixels()[i], &q = ib->pixels()[i];
            fmt::print(
                "  pixel {},{}: {:.1f} % of the relMSE; A ({:.4g}, {:.4g}, {:.4g}), B ({:.4g}, "
                "{:.4g}, {:.4g})\n",
                i % size_t(ia->width()), i / size_t(ia->width()),
                rel_se > 0 ? 100 * per_pixel[k].first / rel_se : 0.0, p.x, p.y, p.z, q.x, q.y, q.z);
        }
        set_exit_code(max_diff <= *tolerance ? 0 : 1);
    });
}

}  // namespace yafrid::cli
