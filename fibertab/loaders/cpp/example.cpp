// example.cpp: open a fibertab table, describe it, and look one pair of directions up.
//
//     g++ -std=c++17 -O2 example.cpp -o fibertab_example $(pkg-config --cflags --libs OpenEXR)
//     ./fibertab_example silk.exr 25 40 -20 -5 0.8     # theta_l phi_l theta_v phi_e in degrees [, H]

#include "fibertab.hpp"

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
    if (argc != 2 && argc != 6 && argc != 7) {
        std::fprintf(stderr, "usage: %s TABLE [THETA_L PHI_L THETA_V PHI_E [H]]  (angles in degrees)\n", argv[0]);
        return 2;
    }
    try {
        const fibertab::Table table = fibertab::Table::load(argv[1]);
        std::printf("%s: %s %s table of %s, axes", argv[1], table.kind().c_str(), table.quantity().c_str(),
                    table.model().c_str());
        for (const fibertab::Axis& a : table.axes())
            std::printf(" %s[%zu: %.6g .. %.6g]", a.name.c_str(), a.count(), a.samples.front(), a.samples.back());
        std::printf("\n");
        if (argc == 2) return 0;
        const double rad = 3.14159265358979323846 / 180.0;
        double x[4];
        for (int k = 0; k < 4; ++k) x[k] = std::atof(argv[2 + k]) * rad;
        const std::array<double, 2> ds = argc == 7 ? table.lookup(x[0], x[1], x[2], x[3], std::atof(argv[6]))
                                                   : table.lookup(x[0], x[1], x[2], x[3]);
        std::printf("diffuse %.9g  specular %.9g\n", ds[0], ds[1]);
    } catch (const fibertab::Error& e) {
        std::fprintf(stderr, "Error (%s): %s\n", e.kind().c_str(), e.what());
        return 1;
    }
    return 0;
}
