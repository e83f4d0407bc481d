// probe.cpp: the C++ loader (fibertab/loaders/cpp/fibertab.hpp) driven by tests/test_cpp_loader.py.
//
//     probe check FILE [MAX_CELLS]   prints "ok", or "KIND<TAB>message" and exits 3
//     probe lookup FILE < queries    one answer line per query line:
//         a TL PL TV PE          lookup(θ_L, φ_L, θ_V, φ_E)
//         h TL PL TV PE H        lookup(…, H)
//         m TL PL TV PE H B      lookup_topology(…, H_math, b)
//         v LT LB LN VT VB VN    eval(L, V) (4-D)      w … H: eval(L, V, H)
//     answers: "%.17g %.17g" (diffuse, specular), or "ERR KIND<TAB>message"

#include "fibertab.hpp"

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <string>

int main(int argc, char** argv) {
    if (argc < 3) return 2;
    const std::string mode = argv[1];
    try {
        if (mode == "check") {
            std::uint64_t max_cells = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : fibertab::MAX_LOAD_CELLS;
            fibertab::Table::load(argv[2], max_cells);
            std::printf("ok\n");
            return 0;
        }
        const fibertab::Table table = fibertab::Table::load(argv[2]);
        std::string line;
        while (std::getline(std::cin, line)) {
            std::istringstream in(line);
            std::string op;
            in >> op;
            double v[7] = {0, 0, 0, 0, 0, 0, 0};
            std::string word;
            for (double& x : v)  // strtod reads "nan" and "inf" too, which operator>> does not
                if (in >> word) x = std::strtod(word.c_str(), nullptr);
            try {
                std::array<double, 2> ds{};
                if (op == "a") ds = table.lookup(v[0], v[1], v[2], v[3]);
                else if (op == "h") ds = table.lookup(v[0], v[1], v[2], v[3], v[4]);
                else if (op == "m") ds = table.lookup_topology(v[0], v[1], v[2], v[3], v[4], v[5]);
                else if (op == "v") ds = table.eval({v[0], v[1], v[2]}, {v[3], v[4], v[5]});
                else if (op == "w") ds = table.eval({v[0], v[1], v[2]}, {v[3], v[4], v[5]}, v[6]);
                else return 2;
                std::printf("%.17g %.17g\n", ds[0], ds[1]);
            } catch (const fibertab::Error& e) {
                std::printf("ERR %s\t%s\n", e.kind().c_str(), e.what());
            }
        }
    } catch (const fibertab::Error& e) {
        std::printf("%s\t%s\n", e.kind().c_str(), e.what());
        return 3;
    }
    return 0;
}
