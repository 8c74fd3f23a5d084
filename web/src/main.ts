console.log("telemesh viewer");
