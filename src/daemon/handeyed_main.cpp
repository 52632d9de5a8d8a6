#include "handeyed.h"

int main(int argc, char** argv) { return handeye::daemon::RunHandeyed(argc, argv); }
