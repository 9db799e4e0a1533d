/* Shared types of the HIL harness: cores, board wiring, measured pulses. */
#ifndef HIL_H
#define HIL_H

#include <stdint.h>
#include <stdio.h>

#include <sim_avr.h>
#include <sim_irq.h>

/* RP_NUM_LEGS, RP_JOINTS_PER_LEG, RP_NUM_SERVOS: the robot's shape. */
#include "ragno_protocol.h"

#define HIL_MAX_IDPINS 4
#define HIL_ADC_CHANNELS 8	/* single-ended inputs ADC0..ADC7 */
#define HIL_PORTS 8		/* I/O ports 'A'..'H' */
#define HIL_PINS 8		/* pins of a port */
#define HIL_UARTS 2		/* UART '0' and '1' */
#define NS_PER_S 1000000000ll
#define NS_PER_US 1000ll

/* Master ADC inputs driven from the body's sensors. */
enum { HIL_AX = 0, HIL_AY, HIL_GZ, HIL_BODY_SIGNALS };

typedef struct {
	char port;		/* 'A'..'G', 0 = not wired */
	uint8_t pin;		/* 0..7 */
} hil_pin_t;

/* The robot's wiring, read from a board file (see board.c). */
typedef struct {
	char master_uart;		/* '0' or '1' */
	hil_pin_t cs[RP_NUM_LEGS];	/* master chip selects, active low */
	int8_t body_adc[HIL_BODY_SIGNALS]; /* master ADC channel, -1 = none */
	hil_pin_t ss;			/* leg SS input, mirrors its cs */
	hil_pin_t servo[RP_JOINTS_PER_LEG]; /* leg servo pulse outputs */
	int8_t pot_adc[RP_JOINTS_PER_LEG]; /* leg ADC channel of each pot */
	hil_pin_t foot;			/* leg foot switch input */
	uint8_t foot_closed_level;	/* pin level when closed */
	hil_pin_t id[HIL_MAX_IDPINS];	/* leg address straps, bit i */
	char master_mcu[32], leg_mcu[32];
	uint32_t master_hz, leg_hz;	/* when the ELF has no .mmcu */
	uint32_t vcc_mv;		/* supply when the ELF declares none */
} hil_board_t;

/* A pin the harness drives, kept across the firmware's PORT/DDR writes. */
typedef struct {
	uint8_t mask[HIL_PORTS], value[HIL_PORTS]; /* port 'A'+i */
} hil_drive_t;

/* One measured servo channel. */
typedef struct {
	uint8_t level;
	avr_cycle_count_t rise;		/* cycle of the last rising edge */
	avr_cycle_count_t fall;		/* cycle of the last falling edge */
	double width_us;		/* last complete pulse */
	int64_t changed_ns;		/* end of the last pulse that changed */
	uint32_t pulses;
} hil_pwm_t;

struct hil_sim;

typedef struct hil_core {
	struct hil_sim *sim;
	avr_t *avr;
	int index;			/* -1 master, 0..5 legs */
	char name[16];
	uint16_t adc_mv[HIL_ADC_CHANNELS]; /* value of each ADC input */
	hil_drive_t drive;
	uint8_t spi_reply;		/* leg: last byte shifted out */
	uint8_t spi_replied;
	hil_pwm_t pwm[RP_JOINTS_PER_LEG];	/* leg: measured pulses */
} hil_core_t;

typedef struct hil_sim {
	hil_board_t board;
	hil_core_t master;
	hil_core_t leg[RP_NUM_LEGS];
	int nlegs;
	int64_t now_ns;			/* simulated time of the quantum end */
	uint8_t cs_level[RP_NUM_LEGS];	/* 0 = selected */
	int selected;			/* leg index, -1 = none */
	uint32_t spi_bytes, spi_unrouted, spi_contention;
	avr_irq_t *master_spi_in;
	avr_irq_t *leg_spi_in[RP_NUM_LEGS];
	uint8_t foot_closed;		/* bit i = leg i switch closed */
	/* Faults a bring-up must find (--swap-cs, --dead-leg): leg i listens
	 * on the master's chip select cs_of[i]; a dead leg never answers. */
	int cs_of[RP_NUM_LEGS];
	uint8_t dead_legs;		/* bit i = leg i's controller dead */
} hil_sim_t;

/* Nanoseconds of simulated time at a cycle count of a core. */
static inline int64_t hil_ns(const hil_core_t *c, avr_cycle_count_t cyc)
{
	return (int64_t)(((unsigned __int128)cyc * NS_PER_S) /
			 c->avr->frequency);
}

/* Cycle count of a core at a simulated time. */
static inline avr_cycle_count_t hil_cycles(const hil_core_t *c, int64_t ns)
{
	return (avr_cycle_count_t)(((unsigned __int128)ns *
				    c->avr->frequency) / NS_PER_S);
}

/* board.c */
void board_defaults(hil_board_t *b);
int board_load(hil_board_t *b, const char *path);

/* wiring.c */
int wire_core(hil_core_t *c, const char *elf, const char *mcu,
	      uint32_t hz, uint32_t vcc_mv);
void wire_spi(hil_sim_t *s, int real_clock);
void wire_legs(hil_sim_t *s);
void wire_body(hil_sim_t *s);
void drive_pin(hil_core_t *c, hil_pin_t p, uint8_t level);
void set_foot(hil_sim_t *s, int leg, int closed);
double pwm_width(const hil_sim_t *s, int servo, int64_t stale_ns);

#endif
