// A float that counts the arithmetic done on it.
#pragma once
#include <cmath>
#include <cstdint>
namespace flop_count {
struct Tally {
    uint64_t add = 0, mul = 0, div = 0, compare = 0, sqrt = 0, exp = 0, log = 0, trig = 0, inverse_trig = 0, other = 0;
};
inline thread_local Tally tally;
struct Counted {
    float v;
    Counted() = default;
    constexpr Counted(float x) : v(x) {}
    constexpr Counted(double x) : v(float(x)) {}
    constexpr Counted(int x) : v(float(x)) {}
    explicit operator int() const { return int(v); }
    explicit operator float() const { return v; }
    explicit operator double() const { return v; }
    Counted& operator+=(Counted b) {
        ++tally.add;
        v += b.v;
        return *this;
    }
    Counted& operator-=(Counted b) {
        ++tally.add;
        v -= b.v;
        return *this;
    }
    Counted& operator*=(Counted b) {
        ++tally.mul;
        v *= b.v;
        return *this;
    }
    Counted& operator/=(Counted b) {
        ++tally.div;
        v /= b.v;
        return *this;
    }
};
inline Counted operator+(Counted a, Counted b) {
    ++tally.add;
    return a.v + b.v;
}
inline Counted operator-(Counted a, Counted b) {
    ++tally.add;
    return a.v - b.v;
}
inline Counted operator*(Counted a, Counted b) {
    ++tally.mul;
    return a.v * b.v;
}
inline Counted operator/(Counted a, Counted b) {
    ++tally.div;
    return a.v / b.v;
}
inline Counted operator-(Counted a) { return -a.v; }
#define FC_CMP(op)                                  \
    inline bool operator op(Counted a, Counted b) { \
        ++tally.compare;                            \
        return a.v op b.v;                          \
    }
FC_CMP(<)
FC_CMP(>)
FC_CMP(<=)
FC_CMP(>=)
FC_CMP(==)
FC_CMP(!=)
#undef FC_CMP
#define FC_F1(name, field)           \
    inline Counted name(Counted a) { \
        ++tally.field;               \
        return std::name(a.v);       \
    }
FC_F1(sqrt, sqrt)
FC_F1(exp, exp) FC_F1(expm1, exp) FC_F1(log, log) FC_F1(log1p, log) FC_F1(erfc, exp) FC_F1(sin, trig) FC_F1(cos, trig)
    FC_F1(acos, inverse_trig) FC_F1(asin, inverse_trig) FC_F1(atan, inverse_trig) FC_F1(floor, other) FC_F1(fabs, other)
#undef FC_F1
        inline Counted atan2(Counted a, Counted b) {
    ++tally.inverse_trig;
    return std::atan2(a.v, b.v);
}
inline Counted pow(Counted a, Counted b) {
    ++tally.exp;
    ++tally.log;
    return std::pow(a.v, b.v);
}
inline Counted fmax(Counted a, Counted b) {
    ++tally.compare;
    return std::fmax(a.v, b.v);
}
inline Counted fmin(Counted a, Counted b) {
    ++tally.compare;
    return std::fmin(a.v, b.v);
}
}  // namespace flop_count
