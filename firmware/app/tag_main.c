/* SPDX-License-Identifier: BSD-3-Clause */
/* lodestone-tag: ranges to its beacons and relays the RangeReports. See app_main.c. */
#include "app_main.h"

int main(int argc, char **argv)
{
	return app_main(NODE_TAG, argc, argv);
}
