/*
 * Stepper: the interface of the Arduino Stepper library (two- or four-wire, full steps),
 * written for cosim. step(n) blocks until n steps are done, one every 60 s / (steps * rpm).
 *
 * Unlike a polling implementation it sleeps between steps, and it keeps the cadence on
 * absolute deadlines in core cycles (the next step is due one step time after the
 * previous one was due, not after the instant it was noticed), so the rate is exact.
 * The coil pins of one port switch together in one BSRR write (see Stepper::output).
 */
#ifndef ARDUINO_STEPPER_H
#define ARDUINO_STEPPER_H

#include <stdint.h>

class Stepper {
public:
    Stepper(int number_of_steps, int pin_1, int pin_2);
    Stepper(int number_of_steps, int pin_1, int pin_2, int pin_3, int pin_4);

    void setSpeed(long what_speed);   /* rpm */
    void step(int steps_to_move);     /* positive: forward */
    int version(void) { return 5; }

private:
    void step_motor(int this_step);
    void output(unsigned pattern);
    uint32_t step_cycles(void) const;

    unsigned long step_delay_us_;
    int number_of_steps_;
    int step_number_;
    int pin_count_;
    int pins_[4];
    uint32_t last_step_cycle_;
    bool started_;
};

#endif
