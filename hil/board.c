/* Board file parser: which pins and ADC channels the harness wires. */
#include <stdlib.h>
#include <string.h>

#include "hil.h"

/* The Ragno robot's chips, unless the board file says otherwise. */
#define DEFAULT_MASTER_HZ 16000000
#define DEFAULT_LEG_HZ 8000000
#define DEFAULT_SUPPLY_MV 5000
/* What a board file may declare. */
#define MIN_HZ 1000
#define MAX_HZ 40000000
#define MIN_SUPPLY_MV 1000
#define MAX_SUPPLY_MV 6000
#define MAX_WORDS 8		/* words of one statement */

/*
 * One statement per line, '#' starts a comment:
 *   master.mcu NAME HZ        used when the ELF has no .mmcu section
 *   leg.mcu NAME HZ
 *   supply MV                 vcc = avcc = aref when the ELF declares none
 *   master.uart N             the UART on the pseudo-terminal (0 or 1)
 *   master.cs LEG PIN         chip select of leg LEG (active low), e.g. B0
 *   master.adc SIGNAL CH      accel_x, accel_y or gyro on ADC channel CH
 *   leg.ss PIN                the leg's SS input; follows its chip select
 *   leg.servo JOINT PIN       servo pulse output of joint 0..2
 *   leg.pot JOINT CH          potentiometer of joint 0..2 on ADC channel CH
 *   leg.foot PIN low|high     foot switch input and its level when closed
 *   leg.id BIT PIN            address strap: PIN = bit BIT of the leg index
 */

void board_defaults(hil_board_t *b)
{
	memset(b, 0, sizeof(*b));
	b->master_uart = '0';
	for (int i = 0; i < HIL_BODY_SIGNALS; i++)
		b->body_adc[i] = -1;
	for (int j = 0; j < RP_JOINTS_PER_LEG; j++)
		b->pot_adc[j] = -1;
	strcpy(b->master_mcu, "atmega128");
	strcpy(b->leg_mcu, "atmega8");
	b->master_hz = DEFAULT_MASTER_HZ;
	b->leg_hz = DEFAULT_LEG_HZ;
	b->vcc_mv = DEFAULT_SUPPLY_MV;
}

static int parse_pin(const char *s, hil_pin_t *p)
{
	if (!s || strlen(s) != 2 || s[0] < 'A' || s[0] > 'G' ||
	    s[1] < '0' || s[1] >= '0' + HIL_PINS)
		return -1;
	p->port = s[0];
	p->pin = (uint8_t)(s[1] - '0');
	return 0;
}

static int parse_int(const char *s, long lo, long hi, long *out)
{
	char *end;
	long v;

	if (!s)
		return -1;
	v = strtol(s, &end, 0);
	if (*end || v < lo || v > hi)
		return -1;
	*out = v;
	return 0;
}

static int statement(hil_board_t *b, char **w, int n)
{
	long v, k;

	if (!strcmp(w[0], "master.mcu") || !strcmp(w[0], "leg.mcu")) {
		int m = w[0][0] == 'm';
		if (n != 3 || strlen(w[1]) >= sizeof(b->leg_mcu) ||
		    parse_int(w[2], MIN_HZ, MAX_HZ, &v))
			return -1;
		strcpy(m ? b->master_mcu : b->leg_mcu, w[1]);
		*(m ? &b->master_hz : &b->leg_hz) = (uint32_t)v;
		return 0;
	}
	if (!strcmp(w[0], "supply")) {
		if (n != 2 ||
		    parse_int(w[1], MIN_SUPPLY_MV, MAX_SUPPLY_MV, &v))
			return -1;
		b->vcc_mv = (uint32_t)v;
		return 0;
	}
	if (!strcmp(w[0], "master.uart")) {
		if (n != 2 || parse_int(w[1], 0, HIL_UARTS - 1, &v))
			return -1;
		b->master_uart = (char)('0' + v);
		return 0;
	}
	if (!strcmp(w[0], "master.cs")) {
		if (n != 3 || parse_int(w[1], 0, RP_NUM_LEGS - 1, &k))
			return -1;
		return parse_pin(w[2], &b->cs[k]);
	}
	if (!strcmp(w[0], "master.adc")) {
		static const char *names[] = { "accel_x", "accel_y", "gyro" };
		if (n != 3 || parse_int(w[2], 0, HIL_ADC_CHANNELS - 1, &v))
			return -1;
		for (int i = 0; i < HIL_BODY_SIGNALS; i++)
			if (!strcmp(w[1], names[i])) {
				b->body_adc[i] = (int8_t)v;
				return 0;
			}
		return -1;
	}
	if (!strcmp(w[0], "leg.ss"))
		return n == 2 ? parse_pin(w[1], &b->ss) : -1;
	if (!strcmp(w[0], "leg.servo")) {
		if (n != 3 || parse_int(w[1], 0, RP_JOINTS_PER_LEG - 1, &k))
			return -1;
		return parse_pin(w[2], &b->servo[k]);
	}
	if (!strcmp(w[0], "leg.pot")) {
		if (n != 3 || parse_int(w[1], 0, RP_JOINTS_PER_LEG - 1, &k) ||
		    parse_int(w[2], 0, HIL_ADC_CHANNELS - 1, &v))
			return -1;
		b->pot_adc[k] = (int8_t)v;
		return 0;
	}
	if (!strcmp(w[0], "leg.foot")) {
		if (n != 3 || parse_pin(w[1], &b->foot))
			return -1;
		if (!strcmp(w[2], "low"))
			b->foot_closed_level = 0;
		else if (!strcmp(w[2], "high"))
			b->foot_closed_level = 1;
		else
			return -1;
		return 0;
	}
	if (!strcmp(w[0], "leg.id")) {
		if (n != 3 || parse_int(w[1], 0, HIL_MAX_IDPINS - 1, &k))
			return -1;
		return parse_pin(w[2], &b->id[k]);
	}
	return -1;
}

int board_load(hil_board_t *b, const char *path)
{
	FILE *f = fopen(path, "r");
	char line[256];
	int lineno = 0;

	if (!f) {
		perror(path);
		return -1;
	}
	while (fgets(line, sizeof(line), f)) {
		char *w[MAX_WORDS], *save = NULL, *hash = strchr(line, '#');
		int n = 0;

		lineno++;
		if (hash)
			*hash = 0;
		for (char *t = strtok_r(line, " \t\r\n", &save);
		     t && n < MAX_WORDS;
		     t = strtok_r(NULL, " \t\r\n", &save))
			w[n++] = t;
		if (n == 0)
			continue;
		if (statement(b, w, n)) {
			fprintf(stderr, "%s:%d: bad statement '%s'\n", path,
				lineno, w[0]);
			fclose(f);
			return -1;
		}
	}
	fclose(f);
	return 0;
}
