# No-load output speed of each servo model at its nominal voltage (datasheet figures; a loaded servo is
# slower). The dry-run report flags a DoF whose commanded peak speed exceeds this. [rev/min]
# Sources: ROBOTIS e-manual spec tables (XL330-M288 103 rpm @5 V, XL430-W250 57 rpm @11.1 V,
# XM430-W350 46 rpm @12 V, MX-28 55 rpm @12 V, AX-12A 59 rpm @12 V); Feetech STS3215 0.222 s/60 deg
# @7.4 V (= 45 rpm); Feetech SCS0009 0.1 s/60 deg @6 V (= 100 rpm).
XL330-M288: 103
XL430-W250: 57
XM430-W350: 46
MX-28: 55
AX-12A: 59
STS3215: 45
SCS0009: 100
