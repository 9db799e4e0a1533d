/* Master configuration: validation, offset and clamping arithmetic. */
#include "config.h"
#include "ragno_protocol.h"
#include "runner.h"

TEST(config_apply_offsets_then_clamps)
{
	mcfg_t c;
	uint8_t cl = 0;

	mcfg_defaults(&c);
	c.offset[4] = 50;
	CHECK_EQ(mcfg_apply(&c, 4, 1500, &cl), 1550);
	CHECK_EQ(cl, 0);
	CHECK_EQ(mcfg_apply(&c, 4, 2080, &cl), RP_PULSE_MAX_US);
	CHECK_EQ(cl, 1);
	cl = 0;
	c.offset[4] = -400;
	CHECK_EQ(mcfg_apply(&c, 4, 0, &cl), RP_PULSE_MIN_US);
	CHECK_EQ(cl, 1);
	cl = 0;
	c.offset[4] = 400;
	CHECK_EQ(mcfg_apply(&c, 4, 65535, &cl), RP_PULSE_MAX_US);
	CHECK_EQ(cl, 1);
}

TEST(config_payload_round_trip_and_validation)
{
	mcfg_t a, b;
	uint8_t p[RP_LEN_CONFIG];

	mcfg_defaults(&a);
	a.offset[0] = -400;
	a.offset[17] = 400;
	a.min[3] = 500;
	a.max[3] = 500;
	a.watchdog_ms = 10000;
	mcfg_to_payload(&a, p);
	mcfg_defaults(&b);
	CHECK(mcfg_from_payload(&b, p));
	CHECK_EQ(b.offset[0], -400);
	CHECK_EQ(b.max[3], 500);
	CHECK_EQ(mcfg_crc(&a), mcfg_crc(&b));
	a.min[3] = 501;
	mcfg_to_payload(&a, p);
	CHECK(!mcfg_from_payload(&b, p));
	CHECK_EQ(b.min[3], 500);		/* untouched on failure */
	a.min[3] = 500;
	a.watchdog_ms = 19;
	mcfg_to_payload(&a, p);
	CHECK(!mcfg_from_payload(&b, p));
	a.watchdog_ms = 20;
	a.max[9] = 2501;
	mcfg_to_payload(&a, p);
	CHECK(!mcfg_from_payload(&b, p));
}
